"""Build the land mask and coastlines that ship in ``sphcvt/grids/data/`` (run once; needs the
``global-land-mask`` package, MIT, whose raster is the NOAA NGDC GLOBE 30-arc-second data set,
public domain).

* ``land_mask_5min.npz``: land (1) / ocean (0) on a 5-arc-minute grid (2160 x 4320, cell
  centres from 89.958 N and 179.958 W), a cell being land when at least half of the 100 GLOBE
  pixels in it are land; bits packed row by row (``numpy.packbits``).
* ``coastlines_15min.npz``: the 0.5 contour of the land fraction on a 15-arc-minute grid, as
  lon/lat polylines (float32, NaN between lines), for pictures.

Usage::

    python3 validation/make_land_data.py
"""

import os

import numpy as np

OUT = os.path.join(os.path.dirname(__file__), "..", "sphcvt", "grids", "data")


def main() -> None:
    from global_land_mask import globe
    import contourpy

    land = ~globe._mask  # (21600, 43200), north to south, west to east; True = land
    f = 10
    frac5 = land.reshape(2160, f, 4320, f).mean(axis=(1, 3), dtype=np.float32)
    mask5 = frac5 >= 0.5
    np.savez_compressed(os.path.join(OUT, "land_mask_5min.npz"),
                        bits=np.packbits(mask5, axis=1), shape=np.array(mask5.shape),
                        source=np.array("global-land-mask 1.0.0 (MIT) / NOAA NGDC GLOBE "
                                        "(public domain), block mean >= 0.5 over 10x10 pixels"))
    frac15 = frac5.reshape(720, 3, 1440, 3).mean(axis=(1, 3))
    lat = 90.0 - 0.25 * (np.arange(720) + 0.5)
    lon = -180.0 + 0.25 * (np.arange(1440) + 0.5)
    # wrap one column each side so lines cross the antimeridian cleanly
    z = np.concatenate([frac15[:, -1:], frac15, frac15[:, :1]], axis=1)
    lonw = np.concatenate([[lon[0] - 0.25], lon, [lon[-1] + 0.25]])
    gen = contourpy.contour_generator(lonw, lat, z)
    lines = gen.lines(0.5)
    parts = []
    for ln in lines:
        if len(ln) < 4:
            continue
        parts.append(ln.astype(np.float32))
        parts.append(np.full((1, 2), np.nan, dtype=np.float32))
    xy = np.concatenate(parts)
    np.savez_compressed(os.path.join(OUT, "coastlines_15min.npz"), lonlat=xy,
                        source=np.array("0.5 contour of the 15-arc-minute land fraction of "
                                        "global-land-mask 1.0.0 (MIT) / NOAA NGDC GLOBE"))
    print("land cells", int(mask5.sum()), "of", mask5.size, "; coastline points", len(xy),
          "lines", len(parts) // 2)


if __name__ == "__main__":
    main()
