"""The paper's Simulink blocks as Drake LeafSystems, one concern per module."""
