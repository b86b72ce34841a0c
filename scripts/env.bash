# Source this file (bash): a shell with the bpo_ros environment made by scripts/setup.
#   source scripts/env.bash
# Python, the console entry points and the interface package bpo_interfaces are then on
# the paths, and ROS traffic stays on this machine.

_bpo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export BPO_ROS_ROOT="${_bpo_root}"
export VIRTUAL_ENV="${_bpo_root}/.venv"
# .venv/lib/bpo_ros holds the console entry points (where `ros2 run bpo_ros ...` looks on
# a ROS install; setup.cfg puts them there).
case ":${PATH}:" in
  *":${VIRTUAL_ENV}/bin:"*) ;;
  *) export PATH="${VIRTUAL_ENV}/lib/bpo_ros:${VIRTUAL_ENV}/bin:${PATH}" ;;
esac
_bpo_site="${_bpo_root}/install/lib/python3.11/site-packages"
case ":${PYTHONPATH:-}:" in
  *":${_bpo_site}:"*) ;;
  *) export PYTHONPATH="${_bpo_site}${PYTHONPATH:+:${PYTHONPATH}}" ;;
esac
case ":${LD_LIBRARY_PATH:-}:" in
  *":${_bpo_root}/install/lib:"*) ;;
  *) export LD_LIBRARY_PATH="${_bpo_root}/install/lib${LD_LIBRARY_PATH:+:${LD_LIBRARY_PATH}}" ;;
esac
# ament index look-ups (rosidl type support, package share directories).
export AMENT_PREFIX_PATH="${_bpo_root}/install:${VIRTUAL_ENV}"
# DDS discovery on loopback only: nothing multicasts onto the machine's network.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# One OpenBLAS thread (bpo_ros/__init__.py says why), also for tests and benchmarks.
export OPENBLAS_NUM_THREADS="${OPENBLAS_NUM_THREADS:-1}"
# A domain of this checkout's own (1..49; tests take 50..101), unless the caller chose one.
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  ROS_DOMAIN_ID=$(( $(printf '%s' "${_bpo_root}" | cksum | cut -d' ' -f1) % 49 + 1 ))
  export ROS_DOMAIN_ID
fi
unset _bpo_root _bpo_site
