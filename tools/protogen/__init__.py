"""Renders protocol/tilde.yaml into C++, Python and Markdown (ODrive-style)."""
