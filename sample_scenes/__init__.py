"""The bundled sample take: a procedural head (head.py) and its performance (sample_take.py)."""
