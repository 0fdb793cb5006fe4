# multiuav on BenchMARL: `paper-multi` (a start and a destination per UAV), 4 UAVs sharing
# the DUs (network_band coupling), smart band switching at T3.
scenario: paper-multi
n_uavs: 4
band_policy: smart
threshold: T3
