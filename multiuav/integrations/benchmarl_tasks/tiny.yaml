# multiuav on BenchMARL: the `tiny` scenario (a 300 m test city, K = 60 moves), 2 UAVs,
# smart band switching. Keys are MultiUAVTorchEnv's arguments (multiuav.integrations.torchrl).
scenario: tiny
n_uavs: 2
band_policy: smart
