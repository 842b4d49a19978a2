"""The robot: its description (robot.yaml), its model file loaded into a plant, package resources."""
