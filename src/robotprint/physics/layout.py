"""Indices of the model vector ``params`` that the compiled kernels read.

A slot that is switched off stores zeros (or code 0), so the kernels need no other flags.
"""

GX, GY, GZ = 0, 1, 2  #: gravitational acceleration, m/s^2 (zero when off)
Q_OVER_M = 3  #: droplet charge over mass, C/kg (zero when the electric slot is off)
ELECTRIC = 4  #: 1 when the pixel field acts, else 0
DRAG_LAW = 5  #: drag law code (registry.BUILTIN["drag"]), 0 = off
RHO_AIR = 6  #: air density, kg/m^3
MU_AIR = 7  #: air viscosity, Pa s
VFX, VFY, VFZ = 8, 9, 10  #: air velocity, m/s
RADIUS = 11  #: droplet radius, m
AREA_OVER_MASS = 12  #: drag reference area pi R^2 over mass, m^2/kg
LORENTZ_Q_OVER_M = 13  #: q/m for the v x B force, C/kg (zero when off)
BX, BY, BZ = 14, 15, 16  #: magnetic field at the origin, T
GRAD_B = 17  #: 9 entries, dB_i/dx_j row-major, T/m
MAG_OVER_M = 26  #: 2 gamma / m for the gradient force, J/(T^2 kg) (zero when off)
CONVECTION = 27  #: convection code, 0 = off, 1 = fixed h, 2 = Whitaker
H_FIXED = 28  #: fixed convection coefficient, W/(m^2 K)
K_AIR = 29  #: air conductivity, W/(m K)
PRANDTL = 30  #: air Prandtl number c_p mu / k
SURFACE_OVER_MC = 31  #: flight surface 4 pi R^2 over m C, m^2 K/J
RADIATION = 32  #: emissivity times sigma, W/(m^2 K^4) (zero when off)
THETA_AMB = 33  #: ambient temperature, K
DRAG_HEAT = 34  #: gamma / C: drag heating is gamma k |u|^2 / C, K s^2/m^2 (zero when off)
SOFTENING2 = 35  #: squared softening length a^2 of the pixel field, m^2
DOMAIN_R2 = 36  #: squared domain radius, m^2
FIELD_SINGLE = 37  #: 1 to sum the pixel field in single precision (seed scheme), else 0
SIZE = 38

