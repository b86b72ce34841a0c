"""bpo_ros: base placement optimisation for coverage mobile manipulation tasks."""

__version__ = '0.1.0'
