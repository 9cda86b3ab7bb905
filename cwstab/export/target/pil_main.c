/* pil_main.c: processor-in-the-loop firmware for QEMU's mps2-an386 (Cortex-M4F).
 *
 * Byte stream over UART0 (CMSDK APB UART at 0x40004000; QEMU connects it to -serial):
 *   at boot the target sends a hello record of 8 little-endian uint32:
 *     "CWS1", variant (1 = constrained), sizeof(cwstab_real_t), sizeof(cwstab_state_t),
 *     SysTick ticks of an empty measurement, ticks of a calibration loop of CAL_INSNS
 *     instructions, CAL_INSNS, cwstab_init's return value
 *   then, per sample, the host sends the measured roll angle (4-byte float32, rad) and the target
 *   answers with 8 uint32: the command (float32 bits, N*m), SysTick ticks around cwstab_step, DAQP
 *   iterations of the step, QP fallbacks, rejected readings, declared sensor failures,
 *   iteration-cap hits (counts since init), and the peak stack use so far (bytes; the stack is
 *   painted at boot).
 * An IMU-estimator build (CWSTAB_IMU_M channels; the hello's variant word carries M in bits 8..15) takes,
 * before each roll reading, a uint32 count q and q samples of M float32 readings (rad, rad/s), each fed to
 * cwstab_imu_sample and timed, and appends 3 uint32 to its answer: q, the most ticks of one of those
 * cwstab_imu_sample calls, and their ticks in all. With two IMUs (CWSTAB_IMU_ISO; bit 16 of the hello's variant
 * word) 3 more: the isolated IMU slots (bit s), the isolations and the re-admissions since init.
 * SysTick counts the processor clock; under QEMU's -icount the clock advances a fixed amount per
 * executed instruction, so ticks measure instructions (the host calibrates them with the loop).
 */
#include <stdint.h>
#include <string.h>

#include "cwstab_controller.h"

#define UART0_DATA (*(volatile uint32_t *)0x40004000u)
#define UART0_STATE (*(volatile uint32_t *)0x40004004u)
#define UART0_CTRL (*(volatile uint32_t *)0x40004008u)
#define UART0_BAUDDIV (*(volatile uint32_t *)0x40004010u)
#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define CAL_LOOPS 5000u
#define CAL_INSNS (2u * CAL_LOOPS) /* subs + bne per loop */
#ifdef CWSTAB_IMU_M
#define PIL_CHANNELS ((uint32_t)CWSTAB_IMU_M)
#else
#define PIL_CHANNELS 0u
#endif
#if defined(CWSTAB_IMU_M) && CWSTAB_IMU_ISO
#define PIL_ISO 1u
#else
#define PIL_ISO 0u
#endif

static cwstab_state_t st;
extern uint32_t _sstack, _estack;
#define STACK_PAINT 0xA5A5A5A5u

/* Paint the unused stack below the current frame (minus a margin) with STACK_PAINT. */
static void paint_stack(void) {
    volatile uint32_t marker = 0u;
    const uintptr_t limit = (uintptr_t)&marker - 64u;
    uint32_t *p = &_sstack;
    while ((uintptr_t)p < limit) *p++ = STACK_PAINT;
}

/* Bytes of stack ever used: from the top down to the lowest overwritten paint word. */
static uint32_t stack_used(void) {
    const uint32_t *p = &_sstack;
    while (p < &_estack && *p == STACK_PAINT) ++p;
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)p);
}

static void put_byte(uint8_t b) {
    while (UART0_STATE & 1u) {
    }
    UART0_DATA = b;
}

static uint8_t get_byte(void) {
    while (!(UART0_STATE & 2u)) {
    }
    return (uint8_t)UART0_DATA;
}

static void put_u32(uint32_t v) {
    put_byte((uint8_t)v);
    put_byte((uint8_t)(v >> 8));
    put_byte((uint8_t)(v >> 16));
    put_byte((uint8_t)(v >> 24));
}

static uint32_t get_u32(void) {
    uint32_t v = get_byte();
    v |= (uint32_t)get_byte() << 8;
    v |= (uint32_t)get_byte() << 16;
    v |= (uint32_t)get_byte() << 24;
    return v;
}

static uint32_t ticks_since(uint32_t t0) { return (t0 - SYST_CVR) & 0x00FFFFFFu; }

static uint32_t calibrate(uint32_t loops) {
    uint32_t t0, t;
    t0 = SYST_CVR;
    if (loops) {
        __asm volatile("1: subs %0, %0, #1\n\tbne 1b" : "+r"(loops) : : "cc");
    }
    t = ticks_since(t0);
    return t;
}

int main(void) {
    uint32_t t_empty, t_cal, flag;
    paint_stack();
    UART0_BAUDDIV = 16u;
    UART0_CTRL = 3u; /* TX and RX enable */
    SYST_RVR = 0x00FFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enable, processor clock, no interrupt */
    flag = (uint32_t)cwstab_init(&st);
    t_empty = calibrate(0u);
    t_cal = calibrate(CAL_LOOPS);
    put_u32(0x31535743u); /* "CWS1" */
    put_u32((uint32_t)cwstab_variant(NULL) | (PIL_CHANNELS << 8) | (PIL_ISO << 16));
    put_u32((uint32_t)sizeof(cwstab_real_t));
    put_u32((uint32_t)cwstab_state_size());
    put_u32(t_empty);
    put_u32(t_cal);
    put_u32(CAL_INSNS);
    put_u32(flag);
    for (;;) {
        uint32_t bits, ticks, t0, tau_bits, iters = 0u, caps = 0u;
        float y, tau;
#ifdef CWSTAB_IMU_M
        uint32_t q = get_u32(), i, c, fast_max = 0u, fast_sum = 0u;
        for (i = 0u; i < q; ++i) {
            cwstab_real_t r[CWSTAB_IMU_M];
            uint32_t t;
            for (c = 0u; c < PIL_CHANNELS; ++c) {
                float v;
                bits = get_u32();
                memcpy(&v, &bits, sizeof v);
                r[c] = (cwstab_real_t)v;
            }
            t0 = SYST_CVR;
            (void)cwstab_imu_sample(&st, r, CWSTAB_IMU_M);
            t = ticks_since(t0);
            fast_sum += t;
            if (t > fast_max) fast_max = t;
        }
#endif
        bits = get_u32();
        memcpy(&y, &bits, sizeof y);
        t0 = SYST_CVR;
        tau = (float)cwstab_step(&st, (cwstab_real_t)y);
        ticks = ticks_since(t0);
#if CWSTAB_CONSTRAINED
        iters = (uint32_t)st.last_iterations;
        caps = (uint32_t)cwstab_qp_iter_cap_hits(&st);
#endif
        memcpy(&tau_bits, &tau, sizeof tau);
        put_u32(tau_bits);
        put_u32(ticks);
        put_u32(iters);
        put_u32((uint32_t)cwstab_qp_fallbacks(&st));
        put_u32((uint32_t)cwstab_rejected(&st));
        put_u32((uint32_t)cwstab_failures(&st));
        put_u32(caps);
        put_u32(stack_used());
#ifdef CWSTAB_IMU_M
        put_u32(q);
        put_u32(fast_max);
        put_u32(fast_sum);
#if CWSTAB_IMU_ISO
        {
            unsigned long counts[2];
            put_u32((uint32_t)cwstab_imu_isolation(&st, counts));
            put_u32((uint32_t)counts[0]);
            put_u32((uint32_t)counts[1]);
        }
#endif
#endif
    }
}
