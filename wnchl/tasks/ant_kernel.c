/* The Ant's per-step pybullet calls in one C call, through pybullet's own C API.
 *
 * AntEnv.step makes seven Python calls into pybullet (torques, stepSimulation, joint
 * states, base pose, 20 link states, base velocity, contacts), four of which request the
 * same actual state and one of which builds 120 tuples. This file issues the same
 * commands through the C API that pybullet's Python functions wrap (examples/pybullet/
 * pybullet.c of pybullet 3.2.7): the torque command, the step, one actual-state request
 * read for the joints, base and links, and one contact request. Queries do not change the
 * world, so the physics and every value read are the same bits as through Python.
 *
 * The functions come as pointers taken from pybullet's library (ant_bind), so nothing
 * links against it. Struct layouts: SharedMemoryPublic.h of the same version.
 */
#include <stddef.h>
#include <string.h>

#include "ant_kernel.h"

typedef void *client_t;
typedef void *cmd_t;
typedef void *status_t;

struct joint_sensor_state { /* b3JointSensorState */
    double position;
    double velocity;
    double force_torque[6];
    double motor_torque;
};

struct link_state { /* b3LinkState */
    double world_position[3];
    double world_orientation[4];
    double local_inertial_position[3];
    double local_inertial_orientation[4];
    double world_link_frame_position[3];
    double world_link_frame_orientation[4];
    double world_linear_velocity[3];
    double world_angular_velocity[3];
    double world_aabb_min[3];
    double world_aabb_max[3];
};

struct contact_point { /* b3ContactPointData */
    int flags, body_a, body_b, link_a, link_b;
    double position_on_a[3], position_on_b[3], normal_on_b[3];
    double distance, normal_force, friction1, friction2;
    double friction_dir1[3], friction_dir2[3];
};

struct contact_information { /* b3ContactInformation */
    int num_contact_points;
    struct contact_point *points;
};

/* EnumSharedMemoryServerStatus and the torque control mode of SharedMemoryPublic.h */
enum { ACTUAL_STATE_DONE = 21, STEP_DONE = 26, CONTACTS_DONE = 39, CONTROL_MODE_TORQUE = 1 };

static int (*can_submit)(client_t);
static status_t (*submit_wait)(client_t, cmd_t);
static int (*status_type)(status_t);
static cmd_t (*step_init)(client_t);
static cmd_t (*control_init)(client_t, int, int);
static int (*set_force)(cmd_t, int, double);
static cmd_t (*state_init)(client_t, int);
static int (*actual_state)(status_t, int *, int *, int *, const double **, const double **,
                           const double **, const double **);
static int (*joint_state)(client_t, status_t, int, struct joint_sensor_state *);
static int (*link_state)(client_t, status_t, int, struct link_state *);
static cmd_t (*contacts_init)(client_t);
static void (*filter_a)(cmd_t, int);
static void (*filter_b)(cmd_t, int);
static void (*contacts_get)(client_t, struct contact_information *);

int ant_bind(void *const fns[ANT_NAPI])
{
    /* dlsym's data pointers into function pointers, by memcpy (POSIX: the same size). */
    void *slots[ANT_NAPI] = {
        &can_submit, &submit_wait, &status_type,  &step_init, &control_init,
        &set_force,  &state_init,  &actual_state, &joint_state, &link_state,
        &contacts_init, &filter_a, &filter_b,     &contacts_get,
    };
    int i;
    if (sizeof(void *) != sizeof(can_submit)) return -1;
    for (i = 0; i < ANT_NAPI; i++)
        if (fns[i] == NULL) return -1;
    for (i = 0; i < ANT_NAPI; i++) memcpy(slots[i], &fns[i], sizeof(void *));
    return 0;
}

int ant_can_submit(void *client) { return can_submit != NULL && client != NULL && can_submit(client); }

static int read_state(client_t sm, int robot, const int rev[ANT_NJ], double out[ANT_NOUT])
{
    const double *q = NULL, *qdot = NULL;
    struct joint_sensor_state js;
    struct link_state ls;
    status_t st;
    int k;
    if (!can_submit(sm)) return -2;
    st = submit_wait(sm, state_init(sm, robot));
    if (status_type(st) != ACTUAL_STATE_DONE) return -3;
    for (k = 0; k < ANT_NJ; k++) {
        if (!joint_state(sm, st, rev[k], &js)) return -4;
        out[k] = js.position;
        out[ANT_NJ + k] = js.velocity;
    }
    actual_state(st, NULL, NULL, NULL, NULL, &q, &qdot, NULL);
    if (q == NULL || qdot == NULL) return -5;
    for (k = 0; k < 7; k++) out[16 + k] = q[k];
    for (k = 0; k < 3; k++) out[23 + k] = qdot[k];
    for (k = 0; k < ANT_NLINKS; k++) {
        if (!link_state(sm, st, k, &ls)) return -6;
        out[26 + k] = ls.world_position[0];
        out[26 + ANT_NLINKS + k] = ls.world_position[1];
    }
    return 0;
}

static int read_feet(client_t sm, int robot, int floor, int feet[4], const int feet_links[4])
{
    struct contact_information ci;
    cmd_t cmd;
    status_t st;
    int i, k;
    if (!can_submit(sm)) return -2;
    cmd = contacts_init(sm);
    filter_a(cmd, robot);
    filter_b(cmd, floor);
    st = submit_wait(sm, cmd);
    if (status_type(st) != CONTACTS_DONE) return -7;
    contacts_get(sm, &ci);
    for (k = 0; k < 4; k++) feet[k] = 0;
    for (i = 0; i < ci.num_contact_points; i++)
        for (k = 0; k < 4; k++)
            if (ci.points[i].link_a == feet_links[k]) feet[k] = 1;
    return ci.num_contact_points;
}

int ant_observe(void *client, int robot, const int rev[ANT_NJ], double out[ANT_NOUT])
{
    return read_state(client, robot, rev, out);
}

int ant_step(void *client, int robot, int floor, const int uidx[ANT_NJ],
             const double forces[ANT_NJ], const int rev[ANT_NJ], double out[ANT_NOUT],
             int feet[4], const int feet_links[4])
{
    cmd_t cmd;
    int k, rc;
    if (!can_submit(client)) return -2;
    cmd = control_init(client, robot, CONTROL_MODE_TORQUE);
    for (k = 0; k < ANT_NJ; k++) set_force(cmd, uidx[k], forces[k]);
    submit_wait(client, cmd);
    if (!can_submit(client)) return -2;
    if (status_type(submit_wait(client, step_init(client))) != STEP_DONE) return -8;
    rc = read_state(client, robot, rev, out);
    if (rc < 0) return rc;
    return read_feet(client, robot, floor, feet, feet_links);
}
