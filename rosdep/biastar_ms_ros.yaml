# rosdep keys this package needs that rosdistro does not define (checked in ros/rosdistro
# rosdep/python.yaml and base.yaml at commit 8468e88c, 2026-08-22: no python3-osqp-pip and no
# python3-osqp; Ubuntu 24.04 and Debian have no apt package of OSQP, so it comes from pip).
# Register it once (README, "rosdep"):
#   echo "yaml file://$PWD/rosdep/biastar_ms_ros.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-biastar_ms_ros.list
#   rosdep update
python3-osqp-pip:
  debian:
    pip:
      packages: [osqp]
  ubuntu:
    pip:
      packages: [osqp]
