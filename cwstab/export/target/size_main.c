/* size_main.c: the smallest firmware around the controller, to measure its footprint: init once,
 * then step forever on a volatile input (the PIL image adds the UART and the counters). */
#include "cwstab_controller.h"

volatile cwstab_real_t cwstab_fw_in;
volatile cwstab_real_t cwstab_fw_out;
static cwstab_state_t cwstab_fw_state;

#ifdef CWSTAB_IMU_M
/* an IMU-estimator build: CWSTAB_IMU_RATIO fast steps per control step, on readings the compiler cannot know */
cwstab_real_t cwstab_fw_imu[CWSTAB_IMU_M];
#endif

int main(void) {
    if (cwstab_init(&cwstab_fw_state) != 0) return 1;
    for (;;) {
#ifdef CWSTAB_IMU_M
        int i;
        for (i = 0; i < CWSTAB_IMU_RATIO; ++i) (void)cwstab_imu_sample(&cwstab_fw_state, cwstab_fw_imu, CWSTAB_IMU_M);
#endif
        cwstab_fw_out = cwstab_step(&cwstab_fw_state, cwstab_fw_in);
    }
}
