"""Simulated KUKA iiwa grasping world."""
