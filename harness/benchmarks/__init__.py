"""Benchmarks: the `cpsdiff bench` registry and its groups (physics, links, flights, campaigns, Ray, viz)."""
