/* startup.c: vector table and reset handler for a bare-metal Cortex-M4F (no C library start-up).
 * Copies .data, zeroes .bss, enables the FPU (CP10/CP11 full access), calls main. */
#include <stdint.h>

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
