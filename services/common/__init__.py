"""Zenoh plumbing shared by every node: config, session lifecycle, liveliness."""
