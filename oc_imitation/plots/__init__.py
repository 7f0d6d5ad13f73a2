"""The paper's figures with matplotlib."""
