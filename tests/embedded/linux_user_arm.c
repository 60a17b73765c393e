/* newlib's system calls as Linux (EABI) system calls, and an entry point, so that a bare-metal
 * Cortex-M image (the exported object, newlib's libc and libm) runs under qemu-arm's user mode:
 * an A-profile core executing the same Thumb-2 and FPv4/FPv5 code. Test support only. */
#include <errno.h>
#include <sys/stat.h>
#include <stddef.h>
#undef errno
extern int errno;

static long sys3(long n, long a, long b, long c) {
    register long r0 __asm__("r0") = a;
    register long r1 __asm__("r1") = b;
    register long r2 __asm__("r2") = c;
    register long r7 __asm__("r7") = n;
    __asm__ volatile("svc 0" : "+r"(r0) : "r"(r1), "r"(r2), "r"(r7) : "memory");
    return r0;
}
static int result(long r) { if (r < 0 && r > -4096) { errno = (int)-r; return -1; } return (int)r; }

int _write(int fd, const char *buf, int n) { return result(sys3(4, fd, (long)buf, n)); }
int _read(int fd, char *buf, int n) { return result(sys3(3, fd, (long)buf, n)); }
int _close(int fd) { return result(sys3(6, fd, 0, 0)); }
int _lseek(int fd, int offset, int whence) { return result(sys3(19, fd, offset, whence)); }
int _open(const char *path, int flags, int mode) {
    int linux_flags = flags & 3;                 /* O_RDONLY, O_WRONLY, O_RDWR agree */
    if (flags & 0x0200) linux_flags |= 0x40;     /* newlib O_CREAT -> Linux */
    if (flags & 0x0400) linux_flags |= 0x200;    /* O_TRUNC */
    if (flags & 0x0008) linux_flags |= 0x400;    /* O_APPEND */
    return result(sys3(5, (long)path, linux_flags, mode));
}
int _fstat(int fd, struct stat *st) { (void)fd; st->st_mode = S_IFCHR; return 0; }
int _isatty(int fd) { return fd < 3; }
void _exit(int status) { sys3(248, status, 0, 0); for (;;) {} }  /* exit_group */
int _kill(int pid, int sig) { (void)pid; (void)sig; errno = EINVAL; return -1; }
int _getpid(void) { return 1; }
static char heap[1 << 22];
static size_t used;
void *_sbrk(ptrdiff_t increment) {
    if (used + increment > sizeof heap) { errno = ENOMEM; return (void *)-1; }
    void *p = heap + used; used += increment; return p;
}

/* Entry: qemu-arm's loader has set up the stack (argc, then argv) and zeroed .bss. */
extern int main(int, char **);
extern void __libc_init_array(void);
extern void exit(int);
void _init(void) {}
void _fini(void) {}
void start_c(int argc, char **argv) {
    __libc_init_array();
    exit(main(argc, argv));
}
__attribute__((naked)) void _start(void) {
    __asm__ volatile("ldr r0, [sp]\n\tadd r1, sp, #4\n\tbl start_c\n");
}
