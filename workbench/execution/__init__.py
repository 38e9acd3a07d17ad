"""Executing scoops: the policy interface, the learned / planner / hybrid policies, the real-time loop."""
