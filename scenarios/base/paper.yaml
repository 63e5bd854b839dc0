# The paper's scenario (configs/paper.yaml) as the library's scenarios run it: the eight
# simulated UAV_A in one vehicle process (a third of the CPU of eight processes), so that the
# library runs side by side on a small machine.
base: ../../configs/paper.yaml
sil:
  vehicles_per_process: 8
