"""Data shipped with sphcvt (each folder has a README naming its source and licence)."""
