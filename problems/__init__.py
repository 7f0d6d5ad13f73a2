"""Task configs of the paper's experiments (installed as ``oc_imitation.problems``; a regular package so that editable installs find it)."""
