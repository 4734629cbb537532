# cf2: a Crazyflie in open air at circle.yaml scale, 1 m gates 2-3.5 m apart.
# These are TrackGenConfig's defaults, so the preset overrides nothing.
{}
