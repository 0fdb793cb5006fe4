# multiuav on BenchMARL: the paper's scenario (2 km city, 5 DUs, destination (1500, 1500,
# 100) m, K = 200 moves), one UAV, smart band switching at the threshold set T3: the task of
# the one-UAV exact optimum (python -m eval.against_optimum).
scenario: paper
n_uavs: 1
band_policy: smart
threshold: T3
