"""GAC3D (Bui, 2021): depth-adaptive (PAC) detection heads and the geometric ground guide."""
