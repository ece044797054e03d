image: willow_garage.png
resolution: 0.050000
origin: [-19.250000, -20.650000, 0.000000]
negate: 0
occupied_thresh: 0.65
free_thresh: 0.196
