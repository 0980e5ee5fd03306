/* Host-only entry points of the SIL build (not part of the ECU image: firmware export leaves
 * them out). hstv_controller_step_flat is hstv_controller_step on flat arrays, so that a
 * compiled batch loop (hstv_hil.model.coupled) can call the core by its address.
 *   in:  steering_angle_deg, turn_in_place, gear (-1 R, 0 N, 1..n; 99 unknown), accelerator,
 *        wheel_left_rad_s, wheel_right_rad_s, engine_rad_s, yaw_rate_rad_s, sensor_ok
 *   out: pump_h, gearbox_brake, mode, fault, curvature_req_1_m, factor, dw_req_rad_s,
 *        dw_meas_rad_s
 */
#define HSTV_FLAT_IN 9
#define HSTV_FLAT_OUT 8
void hstv_controller_step_flat(hstv_controller_t *c, const double *in, double *out);

/* The ECU image's link address for the A2L (hstv_hil.firmware.a2l reads this symbol from the
 * library): each SIL node's own image answers XCP at these addresses. */
extern hstv_ecu_t hstv_ecu;

/* Host-only benchmark: n sensor frames (8 bytes each) through the bare task (bare) or the
 * ECU image with its XCP slave, timed in C (CLOCK_MONOTONIC); the nanoseconds taken. */
long long hstv_bench_frames(hstv_ecu_t *e, const uint32_t *ids, const uint8_t *data, int n,
                            int bare);

/* Host-only: one 10 ms tick of an FMU controller (FMI 2.0 or 3.0 co-simulation) in C, so that
 * the importer's cost is one call (hstv_hil.fmu.controller). in: the 9 values of
 * hstv_controller_step_flat's in; out: pump_h, gearbox_brake, mode, fault,
 * curvature_req_1_m. Per type group (0 real, 1 integer, 2 boolean): the value references set
 * from in[src] * scale and got into out[dst] * scale. Returns the worst status; *call says
 * which call gave it (0-2 set, 3 doStep, 4-6 get) and *terminated an FMI 3 FMU's end. */
#define HSTV_FMI_GROUP_MAX 16
typedef int (*hstv_fmi2_io_t)(void *, const uint32_t *, size_t, void *);
typedef int (*hstv_fmi3_io_t)(void *, const uint32_t *, size_t, void *, size_t);
typedef int (*hstv_fmi2_step_t)(void *, double, double, int);
typedef int (*hstv_fmi3_step_t)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *,
                                double *);
typedef struct {
    void *component;
    int fmi3;
    hstv_fmi2_io_t set2[3], get2[3];
    hstv_fmi3_io_t set3[3], get3[3];
    hstv_fmi2_step_t step2;
    hstv_fmi3_step_t step3;
    size_t set_n[3], get_n[3];
    uint32_t set_vr[3][HSTV_FMI_GROUP_MAX], get_vr[3][HSTV_FMI_GROUP_MAX];
    int set_src[3][HSTV_FMI_GROUP_MAX], get_dst[3][HSTV_FMI_GROUP_MAX];
    double set_scale[3][HSTV_FMI_GROUP_MAX], get_scale[3][HSTV_FMI_GROUP_MAX];
} hstv_fmi_tick_t;
int hstv_fmi_tick(const hstv_fmi_tick_t *k, const double *in, double *out, double t, double h,
                  int *call, int *terminated);
