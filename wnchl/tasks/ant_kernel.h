/* The Ant's per-step pybullet calls in one C call (ant_kernel.c); also the cffi cdef. */
#define ANT_NJ 8
#define ANT_NLINKS 20
#define ANT_NOUT 66 /* q[8], qdot[8], base xyz[3], base quaternion[4], base velocity[3], link x[20], link y[20] */
#define ANT_NAPI 14
int ant_bind(void *const fns[14]);
int ant_can_submit(void *client);
int ant_step(void *client, int robot, int floor, const int uidx[8], const double forces[8],
             const int rev[8], double out[66], int feet[4], const int feet_links[4]);
int ant_observe(void *client, int robot, const int rev[8], double out[66]);
