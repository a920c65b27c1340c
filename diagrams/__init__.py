"""Builders that wire sonographer's LeafSystems and the iiwa MultibodyPlant into Diagrams."""
