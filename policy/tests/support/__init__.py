"""Test support, not part of the installed package: the marker-reach task (marker_reach.py: scene,
camera, scripted expert, demonstrations, success) and its experiment (marker_experiment.py: the
compact DP with and without the camera, trained and evaluated closed loop). Used by
policy/tests/test_vision_closed_loop.py (CI sizes) and bench/policy_vision.py (larger sizes, with
policy/tests put on sys.path)."""
