"""One thin module per executable; each exposes ``main(args=None)``."""
