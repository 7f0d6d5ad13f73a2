"""Shipped URDFs (installed as ``oc_imitation.robots``; a regular package so that editable installs find it)."""
