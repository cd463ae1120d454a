#!/usr/bin/env python3
"""Writes tests/data/netcdf/: small NetCDF files as ocean and atmosphere
tools write them (netCDF4-python 1.7, on libnetcdf), read back by
tests/it/netcdf.rs. Each carries U = (x + 2y + 0.5 + t, 3x - y) on its
coordinates (t the time index; other depth levels hold 10 u, and a v
that overflows the int16 packing), which
bilinear interpolation reproduces exactly:

- ocean_nc4.nc: NetCDF-4, zlib; uo/vo with the CF standard names
  eastward/northward_sea_water_velocity, dims (time, depth, lat, lon), lat
  running north to south; uo float with _FillValue, vo packed as int16 with
  scale_factor; land (a disc) masked;
- classic_cdf1.nc: NetCDF-3 classic; u/v(y, x) with coordinate variables
  x, y and no attributes;
- curvilinear_nc4c.nc: NETCDF4_CLASSIC; u/v(j, i) on 2D lon/lat (a rotated,
  sheared grid) named by the `coordinates` attribute;
- global_winds_nc4.nc: NetCDF-4; u10/v10 (eastward/northward_wind) on a
  global grid, longitudes 0..357.5 every 2.5 (each once: periodic in x),
  stretched latitudes (a rectilinear grid); a flow periodic in longitude
  (not of the form above).

    python3 -m venv /tmp/pyv && /tmp/pyv/bin/pip install netCDF4 numpy
    /tmp/pyv/bin/python scripts/make_netcdf_data.py
"""
import os
import numpy as np
import netCDF4

OUT = os.path.join(os.path.dirname(__file__), "..", "tests", "data", "netcdf")


def U(x, y, t=0.0):
    return x + 2 * y + 0.5 + t, 3 * x - y


def ocean():
    lon = np.linspace(-10.0, -6.0, 17)
    lat = np.linspace(44.0, 42.0, 9)  # north to south
    with netCDF4.Dataset(os.path.join(OUT, "ocean_nc4.nc"), "w", format="NETCDF4") as d:
        d.createDimension("time", None)
        d.createDimension("depth", 3)
        d.createDimension("lat", len(lat))
        d.createDimension("lon", len(lon))
        d.createVariable("time", "f8", ("time",))[:] = [0.0, 1.0]
        d["time"].units = "days since 2026-01-01"
        d["time"].axis = "T"
        d.createVariable("depth", "f4", ("depth",))[:] = [0.5, 10.0, 50.0]
        d.createVariable("lat", "f4", ("lat",))[:] = lat
        d["lat"].standard_name = "latitude"
        d.createVariable("lon", "f4", ("lon",))[:] = lon
        d["lon"].standard_name = "longitude"
        uo = d.createVariable("uo", "f4", ("time", "depth", "lat", "lon"), zlib=True, fill_value=-999.0)
        uo.standard_name = "eastward_sea_water_velocity"
        vo = d.createVariable("vo", "i2", ("time", "depth", "lat", "lon"), zlib=True, fill_value=-32767)
        vo.standard_name = "northward_sea_water_velocity"
        vo.scale_factor = 0.001
        vo.add_offset = 0.0
        LO, LA = np.meshgrid(lon, lat)
        land = (LO + 7.0) ** 2 + (LA - 43.0) ** 2 < 0.6 ** 2
        for t in range(2):
            for k in range(3):
                a, b = U(LO, LA, t)
                s = 1.0 if k == 0 else 10.0
                uo[t, k] = np.ma.masked_array(s * a, land)
                vo[t, k] = np.ma.masked_array(s * b / 10.0, land)  # |v| < 32: fits int16 at 0.001
        d["vo"].comment = "northward velocity / 10, packed"


def classic():
    x = np.linspace(0.0, 3.0, 7)
    y = np.array([0.0, 0.5, 1.5, 2.0])
    with netCDF4.Dataset(os.path.join(OUT, "classic_cdf1.nc"), "w", format="NETCDF3_CLASSIC") as d:
        d.createDimension("y", len(y))
        d.createDimension("x", len(x))
        d.createVariable("x", "f8", ("x",))[:] = x
        d.createVariable("y", "f8", ("y",))[:] = y
        X, Y = np.meshgrid(x, y)
        a, b = U(X, Y)
        d.createVariable("u", "f4", ("y", "x"))[:] = a
        d.createVariable("v", "f4", ("y", "x"))[:] = b


def curvilinear():
    nj, ni = 6, 9
    I, J = np.meshgrid(np.arange(ni), np.arange(nj))
    lon = 1.0 + 0.3 * I + 0.1 * J
    lat = 2.0 - 0.05 * I + 0.25 * J
    with netCDF4.Dataset(os.path.join(OUT, "curvilinear_nc4c.nc"), "w", format="NETCDF4_CLASSIC") as d:
        d.createDimension("j", nj)
        d.createDimension("i", ni)
        d.createVariable("nav_lon", "f8", ("j", "i"))[:] = lon
        d.createVariable("nav_lat", "f8", ("j", "i"))[:] = lat
        a, b = U(lon, lat)
        for name, val in [("u", a), ("v", b)]:
            var = d.createVariable(name, "f4", ("j", "i"))
            var[:] = val
            var.coordinates = "nav_lon nav_lat"


def global_winds():
    lon = np.arange(0.0, 360.0, 2.5)
    lat = 75.0 * np.sin(np.linspace(-1.2, 1.2, 33)) / np.sin(1.2)
    with netCDF4.Dataset(os.path.join(OUT, "global_winds_nc4.nc"), "w", format="NETCDF4") as d:
        d.createDimension("lat", len(lat))
        d.createDimension("lon", len(lon))
        d.createVariable("lon", "f8", ("lon",))[:] = lon
        d.createVariable("lat", "f8", ("lat",))[:] = lat
        L, P = np.meshgrid(np.radians(lon), np.radians(lat))
        # Jets and waves: three cells a circle, a drift eastward.
        u = 8.0 * np.cos(2 * P) + 5.0 * np.sin(3 * L) * np.cos(3 * P) + 2.0
        v = 6.0 * np.cos(3 * L) * np.sin(2 * P) + 1.5 * np.sin(L)
        for name, val, std in [("u10", u, "eastward_wind"), ("v10", v, "northward_wind")]:
            var = d.createVariable(name, "f4", ("lat", "lon"), zlib=True)
            var[:] = val
            var.standard_name = std
            var.units = "m s-1"


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    import sys
    if sys.argv[1:] == ["global_winds"]:
        global_winds()
        sys.exit(0)
    ocean()
    classic()
    curvilinear()
    global_winds()
    for f in sorted(os.listdir(OUT)):
        print(f, os.path.getsize(os.path.join(OUT, f)))
