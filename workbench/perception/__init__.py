"""Perception on the Kinect crop: where the bowl is, and how high its barley stands.

    bowl     `locate_bowl`: HSV segmentation, the rim's depth step, a RANSAC circle in the rim plane
    surface  `barley_surface_from_depth`: the barley's height inside the perceived bowl
    spoon    `spoon_pixels`, `episode_spoon_pixels`: where the spoon is in a crop, from the joint angles alone
"""
