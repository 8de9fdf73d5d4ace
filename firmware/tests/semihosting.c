/* Semihosting for the test images on QEMU: stdio and files go to the host through rdimon, and main's
 * return value becomes QEMU's exit status. */
#include <stdlib.h>

extern void initialise_monitor_handles(void);

__attribute__((constructor)) static void open_semihosting_handles(void) { initialise_monitor_handles(); }

void rip_after_main(int status) { exit(status); }

/* exit() runs the destructor list through _fini; -nostartfiles leaves out the crt files that define it. */
void _fini(void) {}
