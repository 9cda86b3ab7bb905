/* startup.c: vector table and reset handler for a bare-metal Cortex-M4F (no C library start-up).
 * Copies .data, zeroes .bss, enables the FPU (CP10/CP11 full access), calls main. Also the three
 * string.h functions the controller and DAQP need, as plain byte loops: newlib-nano's
 * speed-optimised ones took 724 B of flash, these 80 B (compile with
 * -fno-tree-loop-distribute-patterns, or GCC turns the loops back into calls to themselves). */
#include <stddef.h>
#include <stdint.h>

void *memcpy(void *dst, const void *src, size_t n);
void *memmove(void *dst, const void *src, size_t n);
void *memset(void *dst, int c, size_t n);

void *memcpy(void *dst, const void *src, size_t n) {
    unsigned char *d = dst;
    const unsigned char *s = src;
    while (n--) *d++ = *s++;
    return dst;
}

void *memmove(void *dst, const void *src, size_t n) {
    unsigned char *d = dst;
    const unsigned char *s = src;
    if (d <= s) return memcpy(dst, src, n);
    while (n--) d[n] = s[n];
    return dst;
}

void *memset(void *dst, int c, size_t n) {
    unsigned char *d = dst;
    while (n--) *d++ = (unsigned char)c;
    return dst;
}

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void Default_Handler(void);

void Default_Handler(void) {
    for (;;) {
    }
}

#define HANDLER(f) ((uintptr_t)(f))
__attribute__((section(".vectors"), used)) static const uintptr_t vectors[16] = {
    (uintptr_t)&_estack,      /* initial stack pointer */
    HANDLER(Reset_Handler),   /* reset */
    HANDLER(Default_Handler), /* NMI */
    HANDLER(Default_Handler), /* HardFault */
    HANDLER(Default_Handler), /* MemManage */
    HANDLER(Default_Handler), /* BusFault */
    HANDLER(Default_Handler), /* UsageFault */
    0, 0, 0, 0,               /* reserved */
    HANDLER(Default_Handler), /* SVCall */
    HANDLER(Default_Handler), /* DebugMon */
    0,                        /* reserved */
    HANDLER(Default_Handler), /* PendSV */
    HANDLER(Default_Handler), /* SysTick */
};

void Reset_Handler(void) {
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;) *dst++ = 0u;
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20; /* CPACR: CP10, CP11 full access */
    __asm volatile("dsb\n\tisb");
    (void)main();
    for (;;) {
    }
}
