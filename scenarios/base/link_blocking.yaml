# The paper's link-blocking scenario (configs/link_blocking.yaml), one vehicle process.
base: ../../configs/link_blocking.yaml
sil:
  vehicles_per_process: 8
