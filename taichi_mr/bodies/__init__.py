"""Solid bodies in the flow: their geometry, the Brinkman penalization that enforces
no-slip at their walls, and the forces on them (docs/bodies.md)."""
