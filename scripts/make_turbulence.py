"""A periodic 2D-turbulence snapshot from pyqg, an independent pip-installable
spectral solver (https://pyqg.readthedocs.io): its barotropic model solves the
2D vorticity equation on a doubly periodic square with a pseudo-spectral
method. Decaying turbulence from a random vorticity field of a narrow band
of wavenumbers, run until vortices have formed and merged.

Writes scenes/data/turbulence_pyqg.npy: float32 (ny, nx, 2) = (u, v), row 0
at y min, each node once (x_i = i·L/n: the period is n nodes), which is how
pyqg and every FFT solver store a periodic field.

    python3 -m venv /tmp/pyv && PIP_CONSTRAINT=<(printf 'cython<3\nnumpy<2\n') \
        /tmp/pyv/bin/pip install pyqg
    /tmp/pyv/bin/python scripts/make_turbulence.py

(pyqg 0.7.2 builds only with Cython < 3 and NumPy < 2, hence the constraints.)
"""
import sys

import numpy as np
import pyqg

n = 128
L = 2 * np.pi
m = pyqg.BTModel(L=L, nx=n, beta=0.0, H=1.0, rek=0.0, rd=None, dt=0.005, tmax=40.0, taveint=1e9, ntd=1, log_level=0)
rng = np.random.default_rng(7)
# Random phases in a band of wavenumbers 6-10: many small vortices.
kk = np.sqrt(m.wv2)
amp = np.where((kk > 6) & (kk < 10), 1.0, 0.0)
qh = amp * np.exp(2j * np.pi * rng.random(kk.shape))
q = np.fft.irfft2(qh, s=(n, n)).reshape(1, n, n)
q *= 8.0 / np.abs(q).max()
m.set_q(q)
m.run()
u, v = m.u[0], m.v[0]
out = np.stack([u, v], axis=-1).astype(np.float32)
path = sys.argv[1] if len(sys.argv) > 1 else "scenes/data/turbulence_pyqg.npy"
np.save(path, out)
print(path, out.shape, "max |v|", float(np.hypot(u, v).max()), "t", m.t)
