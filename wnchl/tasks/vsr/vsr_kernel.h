/* Declarations shared by vsr_kernel.c and its cffi binding (kernel.py reads this file
 * as its cdef, so the struct layout is written once). No preprocessor lines: cffi
 * parses it as is; vsr_kernel.c includes <stdint.h> before it. */
typedef struct { double x, y; } vsr_vect;
typedef struct { uintptr_t group; unsigned int categories; unsigned int mask; } vsr_filter;
typedef struct { void *shape; vsr_vect point; vsr_vect normal; double alpha; } vsr_query_info;
typedef void *(*vsr_query_fn)(void *space, vsr_vect a, vsr_vect b, double radius,
                              vsr_filter filter, vsr_query_info *out);
typedef void (*vsr_space_step_fn)(void *space, double dt);
typedef void (*vsr_each_body_fn)(void *space, void *iter, void *data);
typedef double (*vsr_get_angle_fn)(const void *body);
typedef void (*vsr_set_angle_fn)(void *body, double angle);
typedef vsr_vect (*vsr_get_pos_fn)(const void *body);
typedef void (*vsr_set_pos_fn)(void *body, vsr_vect p);
typedef void (*vsr_shapes_fn)(const void *arb, void **a, void **b);

typedef struct {
    /* sizes */
    int n_vox, n_springs, stride, col_angle, col_pos, col_vel, col_w;
    double h;
    /* per corner row (4 per voxel, BL BR TR TL): batch row, cog and arm (square centre - cog) */
    const int *batch_row;
    const double *cog, *arm;
    /* outputs per corner row */
    double *cs, *rot, *org, *sv;
    /* per voxel outputs: centre (2), axis (2), area pre-activation */
    double *centre, *axis, *pre_a;
    /* windows: ring buffers (rows of n_vox, written twice, as sensors.py) */
    double *touch_ring, *vel_ring; /* vel: 2 per voxel */
    double *contacts;
    int touch_window, vel_window;
    /* F = [vx vy interleaved (2N) | a (N) | t (N) | lidar 3 per lidar voxel]; pre = first 3N */
    double *f, *pre;
    /* lidar */
    int n_lidar;
    const int *lidar_voxels;
    const double *ray; /* 3 complex directions (x, y) */
    void *space;
    vsr_query_fn query;
    vsr_filter filter;
    vsr_query_info *info;
    /* springs: per spring end (2 per spring, A then B): corner row, anchor (2), lever to
     * our cog (2), lever to the bare square's centre (2), our body's 1/m and 1/I */
    const int *spring_row;
    const double *anchor, *lever_o, *lever_b, *inv_m, *inv_i;
    double bare_inv_m2, bare_inv_i, w2, hh, h_damp; /* 2/m_bare, 1/I_bare, omega^2, h(2 zeta omega + h omega^2), h */
    double *stiff, *damp;
    /* spring fields in chipmunk memory: base[index[f * S + j]], f = rest, stiffness, damping */
    double *field_base;
    const long long *field_index;
    const double *rest0, *span0, *span1; /* per spring */
    /* Part 3 (vsr_step): signals as given and clipped, the rest lengths' copy */
    const double *act_in;
    double *act, *rest_out;
    /* chipmunk: its step, and pymunk's batched body read (the float array's count and data) */
    vsr_space_step_fn space_step;
    double dt;
    int substeps;
    vsr_each_body_fn each_body;
    void *body_iter, *batch;
    int *raw_num;
    double **raw_arr;
    /* window lengths per reading; the observation: f gathered */
    const int *nt_len, *nv_len;
    double *obs;
    const long long *obs_index;
    int n_obs;
    /* the TOI pass (vsr_toi's tables) and its corrections of the bodies */
    int ccd, n_squares, n_quads;
    const int *sq_row, *sq_body;
    const double *sq_off, *body_cog, *quads, *qbox;
    unsigned char *touch;
    double *events;
    double ccd_h, sq_half, sq_radius, sq_inv_m, sq_inv_i, sq_mass, sq_inertia;
    const double *body_mass, *body_moment;
    void **body_ptr;
    vsr_get_angle_fn get_angle;
    vsr_set_angle_fn set_angle;
    vsr_get_pos_fn get_pos;
    vsr_set_pos_fn set_pos;
    double *moves;
    int *move_order, *move_slot;
    /* contact callbacks: robot and ground shapes (sorted addresses) and what they map to */
    vsr_shapes_fn arb_shapes;
    int n_robot_shapes, n_ground_shapes;
    const uintptr_t *robot_shape, *ground_shape;
    const int *robot_voxel, *robot_square, *ground_quad;
    int n_events;
} vsr_t;

void vsr_predict(vsr_t *k, const double *raw);
double vsr_sense(vsr_t *k, int count, int nt, int nv);
void vsr_springs(vsr_t *k);
void vsr_rest(vsr_t *k, const double *f, double *rest);
double vsr_step(vsr_t *k, int count, int first);
uintptr_t vsr_register(vsr_t *k);
void vsr_unregister(uintptr_t id);
void vsr_on_begin(void *arb, void *space, void *data);
void vsr_on_separate(void *arb, void *space, void *data);
int vsr_toi(const double *rows, int n_squares, const int *sq_row, const int *sq_body,
            const double *sq_off, const double *cog, double h, double sq_half, double sq_radius,
            double inv_m, double inv_i, int n_quads, const double *quads, const double *qbox,
            const unsigned char *touch, double *out, int max_events);
