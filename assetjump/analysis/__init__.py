"""Analysis engine: pure numpy/scipy, no file formats."""
