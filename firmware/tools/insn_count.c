/* A QEMU TCG plugin that counts the guest instructions executed between trace points.
 *
 * Debian's QEMU loads plugins but ships no qemu-plugin.h, so the few API entries used here are declared
 * below, as QEMU 7.2 defines them (plugin API version 1; newer QEMUs keep these signatures).
 *
 *   qemu-system-arm ... -plugin insn_count.so,step_begin=0x...,step_end=0x...,policy_begin=0x...,
 *                       policy_end=0x...,out=counts.txt
 *
 * Every executed instruction adds one to a counter (inline, exact). When the first instruction at a
 * `*_begin` address executes, the counter is remembered; at the matching `*_end` the difference is
 * appended to `out` as "step <n>" or "policy <n>", one line per measured interval, flushed at once. */
#include <inttypes.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the QEMU plugin API (include/qemu/qemu-plugin.h of QEMU 7.2) ---- */
typedef uint64_t qemu_plugin_id_t;
typedef struct qemu_info_t qemu_info_t;
struct qemu_plugin_tb;
struct qemu_plugin_insn;
enum qemu_plugin_cb_flags { QEMU_PLUGIN_CB_NO_REGS, QEMU_PLUGIN_CB_R_REGS, QEMU_PLUGIN_CB_RW_REGS };
enum qemu_plugin_op { QEMU_PLUGIN_INLINE_ADD_U64 };
typedef void (*qemu_plugin_vcpu_tb_trans_cb_t)(qemu_plugin_id_t id, struct qemu_plugin_tb *tb);
typedef void (*qemu_plugin_vcpu_udata_cb_t)(unsigned int vcpu_index, void *userdata);
void qemu_plugin_register_vcpu_tb_trans_cb(qemu_plugin_id_t id, qemu_plugin_vcpu_tb_trans_cb_t cb);
size_t qemu_plugin_tb_n_insns(const struct qemu_plugin_tb *tb);
struct qemu_plugin_insn *qemu_plugin_tb_get_insn(const struct qemu_plugin_tb *tb, size_t idx);
uint64_t qemu_plugin_insn_vaddr(const struct qemu_plugin_insn *insn);
void qemu_plugin_register_vcpu_insn_exec_cb(struct qemu_plugin_insn *insn, qemu_plugin_vcpu_udata_cb_t cb,
                                            enum qemu_plugin_cb_flags flags, void *userdata);
void qemu_plugin_register_vcpu_insn_exec_inline(struct qemu_plugin_insn *insn, enum qemu_plugin_op op,
                                                void *ptr, uint64_t imm);
#define QEMU_PLUGIN_EXPORT __attribute__((visibility("default")))
QEMU_PLUGIN_EXPORT int qemu_plugin_version = 1;
/* ---- end of the API declarations ---- */

enum { STEP, POLICY, INTERVALS };
static const char *const interval_names[INTERVALS] = {"step", "policy"};

typedef struct {
    uint64_t begin_address;
    uint64_t end_address;
    uint64_t started_at;
    bool open;
} interval;

static interval intervals[INTERVALS];
static uint64_t executed; /* one vCPU (mps2-an386 has one core) */
static FILE *out;

static void on_begin(unsigned int vcpu, void *userdata)
{
    (void)vcpu;
    interval *measured = userdata;
    measured->started_at = executed;
    measured->open = true;
}

static void on_end(unsigned int vcpu, void *userdata)
{
    (void)vcpu;
    interval *measured = userdata;
    if (!measured->open) {
        return;
    }
    measured->open = false;
    fprintf(out, "%s %" PRIu64 "\n", interval_names[measured - intervals], executed - measured->started_at);
    fflush(out);
}

static void on_translate(qemu_plugin_id_t id, struct qemu_plugin_tb *tb)
{
    (void)id;
    size_t count = qemu_plugin_tb_n_insns(tb);
    for (size_t i = 0; i < count; ++i) {
        struct qemu_plugin_insn *insn = qemu_plugin_tb_get_insn(tb, i);
        uint64_t address = qemu_plugin_insn_vaddr(insn);
        /* The marks run before the instruction's own count: an interval is the instructions from the
         * first of begin up to, not including, the first of end. */
        for (int k = 0; k < INTERVALS; ++k) {
            if (address == intervals[k].begin_address) {
                qemu_plugin_register_vcpu_insn_exec_cb(insn, on_begin, QEMU_PLUGIN_CB_NO_REGS, &intervals[k]);
            }
            if (address == intervals[k].end_address) {
                qemu_plugin_register_vcpu_insn_exec_cb(insn, on_end, QEMU_PLUGIN_CB_NO_REGS, &intervals[k]);
            }
        }
        qemu_plugin_register_vcpu_insn_exec_inline(insn, QEMU_PLUGIN_INLINE_ADD_U64, &executed, 1);
    }
}

QEMU_PLUGIN_EXPORT int qemu_plugin_install(qemu_plugin_id_t id, const qemu_info_t *info, int argc, char **argv)
{
    (void)info;
    struct {
        const char *key;
        uint64_t *address;
    } const addresses[] = {
        {"step_begin", &intervals[STEP].begin_address},
        {"step_end", &intervals[STEP].end_address},
        {"policy_begin", &intervals[POLICY].begin_address},
        {"policy_end", &intervals[POLICY].end_address},
    };
    const char *path = "insn_count.txt";
    for (int i = 0; i < argc; ++i) {
        char *value = strchr(argv[i], '=');
        if (!value) {
            fprintf(stderr, "insn_count: argument '%s' is not key=value\n", argv[i]);
            return -1;
        }
        *value++ = 0;
        bool known = strcmp(argv[i], "out") == 0;
        if (known) {
            path = value;
        }
        for (size_t k = 0; k < sizeof(addresses) / sizeof(addresses[0]); ++k) {
            if (strcmp(argv[i], addresses[k].key) == 0) {
                *addresses[k].address = strtoull(value, NULL, 0) & ~1ull; /* without the Thumb bit */
                known = true;
            }
        }
        if (!known) {
            fprintf(stderr, "insn_count: unknown argument '%s'\n", argv[i]);
            return -1;
        }
    }
    out = fopen(path, "w");
    if (!out) {
        fprintf(stderr, "insn_count: cannot open %s\n", path);
        return -1;
    }
    qemu_plugin_register_vcpu_tb_trans_cb(id, on_translate);
    return 0;
}
