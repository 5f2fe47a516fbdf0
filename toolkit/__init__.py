"""Learners, training and the shared policy interface."""
