"""Layer 8: figures, pictures, Graphviz exports."""
