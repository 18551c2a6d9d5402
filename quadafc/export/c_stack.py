"""What an exported C library says about flight stacks: its README and a worked wrapper
for the Crazyflie's out-of-tree controller API (:mod:`quadafc.export.c_library`).

The wrapper maps the firmware's state, sensor and set-point structs onto quadafc's
measurement and reference records and the controller's U1..U4 onto a force-and-torque
command. ``crazyflie/stubs/`` holds stand-ins for the firmware headers, with only the
fields the wrapper reads, so the wrapper compiles (and is compiled by the tests) without
the firmware; in a firmware build the real headers take their place.
"""

from __future__ import annotations

__all__ = ["crazyflie_files", "readme"]

_STUB_TYPES = """/* Stand-in for crazyflie-firmware's stabilizer_types.h: only the fields
 * the wrapper reads or writes, with the firmware's names and units. In a firmware build the real
 * header is used instead (there control_t holds the torques in a union). */
#ifndef STABILIZER_TYPES_H
#define STABILIZER_TYPES_H
#include <stdint.h>

typedef uint32_t stabilizerStep_t;
typedef struct { uint32_t timestamp; float x, y, z; } point_t;       /* m */
typedef struct { uint32_t timestamp; float x, y, z; } velocity_t;    /* m/s */
typedef struct { uint32_t timestamp; float x, y, z; } acc_t;         /* Gs (state) */
typedef struct { uint32_t timestamp; float roll, pitch, yaw; } attitude_t;  /* deg */
typedef struct { float x, y, z; } Axis3f;

typedef struct {
  attitude_t attitude; /* deg; pitch is positive nose-down (the legacy CF2 convention) */
  point_t position;
  velocity_t velocity;
  acc_t acc;           /* world frame, gravity removed, in Gs */
} state_t;

typedef struct {
  Axis3f gyro;         /* deg/s, body frame */
  Axis3f acc;          /* Gs, body frame */
} sensorData_t;

typedef struct {
  attitude_t attitude; /* deg */
  point_t position;
  velocity_t velocity;
  acc_t acceleration;  /* m/s^2 */
} setpoint_t;

typedef enum { controlModeLegacy = 0, controlModeForceTorque = 1 } control_mode_t;

typedef struct {
  control_mode_t controlMode;
  float thrustSi;                 /* N */
  float torqueX, torqueY, torqueZ; /* N m */
} control_t;

#endif
"""

_STUB_CONTROLLER = """/* Stand-in for crazyflie-firmware's controller.h (the out-of-tree
 * entry points). */
#ifndef CONTROLLER_H
#define CONTROLLER_H
#include <stdbool.h>
#include "stabilizer_types.h"

#define RATE_MAIN_LOOP 1000
#define RATE_500_HZ 500
#define RATE_DO_EXECUTE(RATE_HZ, TICK) (((TICK) % (RATE_MAIN_LOOP / (RATE_HZ))) == 0)

void controllerOutOfTreeInit(void);
bool controllerOutOfTreeTest(void);
void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep);
#endif
"""

_WRAPPER = """/* controller_@N@.c: the @N@ controller (exported by quadafc) as a Crazyflie
 * out-of-tree controller. Build it in an OOT app (app-config: CONFIG_CONTROLLER_OOT=y)
 * with @N@.c beside it; select the controller with the parameter stabilizer.controller.
 *
 * The records: meas[] is the state estimate in the paper's order and units (rad, m),
 * converted from the firmware's degrees and Gs; the angular accelerations, which no
 * sensor gives, are the gyro's finite difference; the previous command is what this
 * wrapper sent. ref[] holds the position and yaw set-points and their derivatives.
 */
#include <math.h>
#include <string.h>

#include "controller.h"
#include "@N@.h"

#define RATE_HZ RATE_500_HZ
#define G0 9.81f
#define DEG ((@N@_real)(3.14159265358979323846 / 180.0))

static @N@_state ctl;
static @N@_real meas[@U@_N_MEAS];
static @N@_real ref[@U@_N_REF];
static @N@_real u[@U@_N_U];
static @N@_real rate_prev[3];
static int started;

void controllerOutOfTreeInit(void)
{
  @N@_init(&ctl);
  memset(meas, 0, sizeof(meas));
  memset(ref, 0, sizeof(ref));
  memset(u, 0, sizeof(u));
  memset(rate_prev, 0, sizeof(rate_prev));
  started = 0;
}

bool controllerOutOfTreeTest(void)
{
  return true;
}

void controllerOutOfTree(control_t *control, const setpoint_t *setpoint,
                         const sensorData_t *sensors, const state_t *state,
                         const stabilizerStep_t stabilizerStep)
{
  const @N@_real ts = (@N@_real)1.0 / RATE_HZ;
  @N@_real phi, theta, p, q, r, rates[3];
  int i;
  if (!RATE_DO_EXECUTE(RATE_HZ, stabilizerStep)) {
    return;
  }
  phi = state->attitude.roll * DEG;
  theta = -state->attitude.pitch * DEG; /* the firmware's pitch is nose-down positive */
  p = sensors->gyro.x * DEG;
  q = sensors->gyro.y * DEG;
  r = sensors->gyro.z * DEG;
  /* body rates -> Euler-angle rates (the paper's states) */
  rates[0] = p + (q * sinf(phi) + r * cosf(phi)) * tanf(theta);
  rates[1] = q * cosf(phi) - r * sinf(phi);
  rates[2] = (q * sinf(phi) + r * cosf(phi)) / cosf(theta);

  meas[@U@_M_T] = (@N@_real)stabilizerStep / RATE_MAIN_LOOP;
  meas[@U@_M_TS] = ts;
  meas[@U@_M_STATE + 0] = state->position.x;
  meas[@U@_M_STATE + 1] = state->position.y;
  meas[@U@_M_STATE + 2] = state->position.z;
  meas[@U@_M_STATE + 3] = phi;
  meas[@U@_M_STATE + 4] = theta;
  meas[@U@_M_STATE + 5] = state->attitude.yaw * DEG;
  meas[@U@_M_STATE + 6] = state->velocity.x;
  meas[@U@_M_STATE + 7] = state->velocity.y;
  meas[@U@_M_STATE + 8] = state->velocity.z;
  for (i = 0; i < 3; i++) {
    meas[@U@_M_STATE + 9 + i] = rates[i];
    meas[@U@_M_ACC + 3 + i] = started ? (rates[i] - rate_prev[i]) / ts : 0;
    rate_prev[i] = rates[i];
  }
  meas[@U@_M_ACC + 0] = state->acc.x * G0;
  meas[@U@_M_ACC + 1] = state->acc.y * G0;
  meas[@U@_M_ACC + 2] = state->acc.z * G0;
  for (i = 0; i < 4; i++) {
    meas[@U@_M_UPREV + i] = u[i];
  }
  meas[@U@_M_BARO] = NAN;

  ref[@U@_R_POS + 0] = setpoint->position.x;
  ref[@U@_R_POS + 1] = setpoint->position.y;
  ref[@U@_R_POS + 2] = setpoint->position.z;
  ref[@U@_R_POS + 3] = setpoint->attitude.yaw * DEG;
  ref[@U@_R_VEL + 0] = setpoint->velocity.x;
  ref[@U@_R_VEL + 1] = setpoint->velocity.y;
  ref[@U@_R_VEL + 2] = setpoint->velocity.z;
  ref[@U@_R_ACC + 0] = setpoint->acceleration.x;
  ref[@U@_R_ACC + 1] = setpoint->acceleration.y;
  ref[@U@_R_ACC + 2] = setpoint->acceleration.z;

  @N@_step(&ctl, meas, ref, u);
  started = 1;

  control->controlMode = controlModeForceTorque;
  control->thrustSi = (float)u[0];
  control->torqueX = (float)u[1];
  control->torqueY = (float)u[2];
  control->torqueZ = (float)u[3];
}
"""


def crazyflie_files(n: str) -> dict[str, str]:
    """The Crazyflie wrapper of library ``n`` and its stub headers."""
    text = _WRAPPER.replace("@N@", n).replace("@U@", n.upper())
    return {
        f"crazyflie/controller_{n}.c": text,
        "crazyflie/stubs/stabilizer_types.h": _STUB_TYPES,
        "crazyflie/stubs/controller.h": _STUB_CONTROLLER,
    }


def readme(n: str, scheme: str, real: str, np_: int, nx: int, warnings: tuple[str, ...]) -> str:
    """The library folder's README."""
    N = n.upper()
    warn = ""
    if warnings:
        warn = "\n## What float changes\n\n" + "\n".join(f"- {w}" for w in warnings) + "\n"
    return f"""# `{n}`: the {scheme} controller as C

Generated by `quadafc export-c` from the controller's own Python source; do not edit
(export again instead). content hash: @@HASH@@

- `{n}.h`, `{n}.c`: the library, C99, real type `{real}` (`{n}_real`). No heap, no
  global that changes, nothing from the C library but `math.h` (link with `-lm`).
- `{n}_sil.c`: the entry quadafc's own loop calls (`scheme = "c"`); leave it out of a
  flight build.
- `crazyflie/`: a Crazyflie out-of-tree controller wrapping it (below).
- `export.json`: the facts quadafc reads to load the library.

## Calling it

```c
#include "{n}.h"

static {n}_state ctl;                 /* {np_} parameters and {nx} state values */
{n}_real meas[{N}_N_MEAS], ref[{N}_N_REF], u[{N}_N_U];

{n}_init(&ctl);                       /* once, before the first sample */
/* every control sample (meas[{N}_M_TS] seconds apart): */
{n}_step(&ctl, meas, ref, u);         /* u = U1 [N], U2, U3, U4 [N m] */
```

The header lists every slot of `meas` and `ref` with its unit. The measurement record
holds the time and the sample time, the state in the paper's order (x, y, z, phi, theta,
psi, then their time derivatives: Euler-angle rates, not body rates), the accelerations
AFC uses (linear in the world frame, and the Euler angles' second derivatives), the
command applied over the previous sample, and the barometer's altitude (NaN without one).
The reference record holds the x, y, z, psi set-points and their first three derivatives
(zero for a step).

`{n}_step_with(p, x, meas, ref, u)` is the same step on a parameter table and a state
held elsewhere (a parameter server, a second instance). The baked-in parameters are
`{n}_default_params`.

## On a Crazyflie

`crazyflie/controller_{n}.c` implements the firmware's out-of-tree controller entry
points (`controllerOutOfTreeInit`, `controllerOutOfTreeTest`, `controllerOutOfTree`). At
500 Hz it converts the state estimate (degrees, Gs, the legacy nose-down pitch) to the
measurement record, differentiates the gyro for the angular accelerations, copies the
set-point, calls `{n}_step` and returns the result as a force-and-torque command
(`controlModeForceTorque`). Put the two C files in an out-of-tree app with
`CONFIG_CONTROLLER_OOT=y`. The `stubs/` headers stand in for the firmware's so the
wrapper compiles on its own:

```sh
cc -std=c99 -Wall -Wextra -pedantic -Icrazyflie/stubs -I. -c crazyflie/controller_{n}.c
```

The controller was designed for the vehicle quadafc simulated (its mass, inertia and
gains are in the parameter table): on another vehicle, export it from a scenario that
describes that vehicle.
{warn}"""
