/* See hstv_xcp.h. Packet layouts: ASAM MCD-1 XCP V1.5, part 2 (protocol layer); byte order
 * Intel, address granularity BYTE, DAQ identification by absolute ODT number. */
#include "hstv_xcp.h"

#include <string.h>

#include "hstv_can.h"

enum {
    CONNECT = 0xFF, DISCONNECT = 0xFE, GET_STATUS = 0xFD, SYNCH = 0xFC,
    GET_COMM_MODE_INFO = 0xFB, GET_ID = 0xFA, SET_MTA = 0xF6, UPLOAD = 0xF5,
    SHORT_UPLOAD = 0xF4, DOWNLOAD = 0xF0, DOWNLOAD_NEXT = 0xEF, SHORT_DOWNLOAD = 0xED,
    SET_DAQ_PTR = 0xE2, WRITE_DAQ = 0xE1, SET_DAQ_LIST_MODE = 0xE0,
    START_STOP_DAQ_LIST = 0xDE, START_STOP_SYNCH = 0xDD, GET_DAQ_PROCESSOR_INFO = 0xDA,
    GET_DAQ_RESOLUTION_INFO = 0xD9, GET_DAQ_EVENT_INFO = 0xD7, FREE_DAQ = 0xD6,
    ALLOC_DAQ = 0xD5, ALLOC_ODT = 0xD4, ALLOC_ODT_ENTRY = 0xD3
};
enum {
    ERR_CMD_SYNCH = 0x00, ERR_DAQ_ACTIVE = 0x11, ERR_CMD_UNKNOWN = 0x20, ERR_CMD_SYNTAX = 0x21,
    ERR_OUT_OF_RANGE = 0x22, ERR_ACCESS_DENIED = 0x24, ERR_SEQUENCE = 0x29,
    ERR_DAQ_CONFIG = 0x2A, ERR_MEMORY_OVERFLOW = 0x30
};
enum { TIMESTAMP_BYTES = 2, MODE_TIMESTAMP = 0x10, MODE_UNSUPPORTED = 0x02 | 0x20 | 0x01 };
enum { READ = 1, WRITE = 2 };

static uint16_t le16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static void put32(uint8_t *p, uint32_t v)
{
    int i;
    for (i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}

/* the image's bytes [address, address + n) if all of them lie in one region allowed for
 * `access`, else NULL */
static uint8_t *reach(hstv_ecu_t *e, uint32_t address, unsigned n, int access)
{
    static const struct {
        size_t offset, size;
        int access;
    } regions[] = {
        {offsetof(hstv_ecu_t, page), sizeof(hstv_cal_page_t), READ | WRITE},
        {offsetof(hstv_ecu_t, signals), sizeof(hstv_signals_t), READ},
        {offsetof(hstv_ecu_t, names), sizeof(((hstv_ecu_t *)0)->names), READ},
    };
    uint32_t offset = address - e->xcp.base; /* wraps below base: then beyond every region */
    size_t r;
    for (r = 0; r < sizeof regions / sizeof regions[0]; r++)
        if (offset >= regions[r].offset && n <= regions[r].size &&
            offset - regions[r].offset <= regions[r].size - n)
            return (regions[r].access & access) ? (uint8_t *)e + offset : NULL;
    return NULL;
}

/* the page to the core, between two steps */
static void commit(hstv_ecu_t *e)
{
    hstv_controller_t *c = &e->task.controller;
    if (!e->xcp.page_dirty || e->xcp.block_left) return;
    e->xcp.page_dirty = 0;
    if (!hstv_config_valid(&e->page.cal, &e->page.cfg)) {
        e->page.cal = c->cal;
        e->page.cfg = c->cfg;
        e->signals.cal_rejected++;
        return;
    }
    c->cal = e->page.cal;
    c->cfg = e->page.cfg;
    e->signals.cal_writes++;
}

static void refresh_signals(hstv_ecu_t *e)
{
    const hstv_controller_t *c = &e->task.controller;
    const hstv_measurements_t *m = &e->task.m;
    hstv_signals_t *s = &e->signals;
    s->k_req_1_m = (float)c->k_req_1_m;
    s->k_cmd_1_m = (float)c->k_cmd_1_m;
    s->factor = (float)c->factor;
    s->correction = (float)c->correction;
    s->dw_req_rad_s = (float)c->dw_req_rad_s;
    s->dw_meas_rad_s = (float)c->dw_meas_rad_s;
    s->p_term_rad_s = (float)c->p_term_rad_s;
    s->integral_rad_s = (float)c->integral_rad_s;
    s->pump_h = (float)c->h;
    s->steering_angle_deg = (float)m->steering_angle_deg;
    s->accelerator = (float)m->accelerator;
    s->wheel_left_rad_s = (float)m->wheel_left_rad_s;
    s->wheel_right_rad_s = (float)m->wheel_right_rad_s;
    s->engine_rad_s = (float)m->engine_rad_s;
    s->yaw_rate_rad_s = (float)m->yaw_rate_rad_s;
    s->steps = (uint32_t)c->ticks;
    s->rejected_frames = (uint32_t)e->task.rejected;
    s->mode = (uint8_t)c->mode;
    s->fault = (uint8_t)c->fault;
    s->safe_mode = (uint8_t)e->task.safe_mode;
    s->sensor_ok = (uint8_t)m->sensor_ok;
    s->gear = (int8_t)m->gear;
    s->turn_in_place = (uint8_t)m->turn_in_place;
    s->sensor_counter = (uint8_t)e->task.set_counter;
}

static void daq_clear(hstv_xcp_t *x)
{
    x->daq_count = x->odt_count = x->entry_count = 0;
    x->ptr_valid = 0;
}

static int daq_running(const hstv_xcp_t *x)
{
    int d;
    for (d = 0; d < x->daq_count; d++)
        if (x->daq[d].running) return 1;
    return 0;
}

/* an ODT's bytes after its identifier: its entries, and the timestamp in a list's first */
static unsigned odt_bytes(const hstv_xcp_t *x, const hstv_xcp_daq_t *d, unsigned odt)
{
    unsigned n = (odt == d->odts.first && (d->mode & MODE_TIMESTAMP)) ? TIMESTAMP_BYTES : 0u;
    unsigned i;
    for (i = 0; i < x->odt[odt].count; i++) n += x->entry[x->odt[odt].first + i].size;
    return n;
}

/* the step event: one DTO per ODT of each running list due at this step */
static int daq_event(hstv_ecu_t *e, hstv_can_frame_t *out)
{
    hstv_xcp_t *x = &e->xcp;
    int n = 0, d;
    x->timestamp++;
    for (d = 0; d < x->daq_count; d++) {
        hstv_xcp_daq_t *l = &x->daq[d];
        unsigned o;
        if (!l->running || --l->countdown > 0) continue;
        l->countdown = l->prescaler;
        for (o = l->odts.first; o < (unsigned)(l->odts.first + l->odts.count); o++) {
            hstv_can_frame_t *f = &out[n++];
            unsigned pos = 1, i;
            f->id = HSTV_XCP_RES_ID;
            f->data[0] = (uint8_t)o; /* absolute ODT number */
            if (o == l->odts.first && (l->mode & MODE_TIMESTAMP)) {
                f->data[1] = (uint8_t)x->timestamp;
                f->data[2] = (uint8_t)(x->timestamp >> 8);
                pos = 3;
            }
            for (i = 0; i < x->odt[o].count; i++) {
                const hstv_xcp_entry_t *en = &x->entry[x->odt[o].first + i];
                /* checked readable at WRITE_DAQ, and the regions do not move */
                memcpy(&f->data[pos], reach(e, en->address, en->size, READ), en->size);
                pos += en->size;
            }
            f->len = (uint8_t)pos;
        }
    }
    return n;
}

static int error(hstv_can_frame_t *f, uint8_t code)
{
    f->data[0] = 0xFE;
    f->data[1] = code;
    f->len = 2;
    return 1;
}

static int ok(hstv_can_frame_t *f, unsigned len)
{
    f->data[0] = 0xFF;
    f->len = (uint8_t)len;
    return 1;
}

static int transfer_up(hstv_ecu_t *e, uint32_t address, unsigned n, hstv_can_frame_t *f)
{
    const uint8_t *p;
    if (n < 1 || n > 7) return error(f, ERR_OUT_OF_RANGE);
    p = reach(e, address, n, READ);
    if (p == NULL) return error(f, ERR_ACCESS_DENIED);
    memcpy(&f->data[1], p, n);
    e->xcp.mta = address + n;
    return ok(f, 1 + n);
}

static int transfer_down(hstv_ecu_t *e, const uint8_t *data, unsigned n, hstv_can_frame_t *f)
{
    uint8_t *p = reach(e, e->xcp.mta, n, WRITE);
    if (p == NULL) {
        e->xcp.block_left = 0;
        return error(f, ERR_ACCESS_DENIED);
    }
    memcpy(p, data, n);
    e->xcp.mta += n;
    e->xcp.page_dirty = 1;
    return 0;
}

/* DOWNLOAD: up to 6 bytes at once, or the first 6 of a master block of n bytes */
static int download(hstv_ecu_t *e, const uint8_t *d, size_t len, hstv_can_frame_t *f)
{
    unsigned n = d[1], now = n < 6u ? n : 6u;
    if (n < 1 || n > HSTV_XCP_MAX_BS * 6u) return error(f, ERR_OUT_OF_RANGE);
    if (len < 2 + now) return error(f, ERR_CMD_SYNTAX);
    if (reach(e, e->xcp.mta, n, WRITE) == NULL) return error(f, ERR_ACCESS_DENIED);
    transfer_down(e, &d[2], now, f);
    e->xcp.block_left = n - now;
    return e->xcp.block_left ? 0 : ok(f, 1);
}

static int download_next(hstv_ecu_t *e, const uint8_t *d, size_t len, hstv_can_frame_t *f)
{
    unsigned left = d[1], now = left < 6u ? left : 6u;
    if (e->xcp.block_left == 0 || left != e->xcp.block_left) {
        e->xcp.block_left = 0;
        return error(f, ERR_SEQUENCE);
    }
    if (len < 2 + now) {
        e->xcp.block_left = 0;
        return error(f, ERR_CMD_SYNTAX);
    }
    if (transfer_down(e, &d[2], now, f)) return 1;
    e->xcp.block_left = left - now;
    return e->xcp.block_left ? 0 : ok(f, 1);
}

static int alloc(hstv_xcp_t *x, uint8_t pid, const uint8_t *d, hstv_can_frame_t *f)
{
    unsigned daq = le16(&d[2]), i;
    if (daq_running(x)) return error(f, ERR_DAQ_ACTIVE);
    if (pid == ALLOC_DAQ) {
        if (x->odt_count) return error(f, ERR_SEQUENCE);
        if (daq > HSTV_XCP_MAX_DAQ) return error(f, ERR_MEMORY_OVERFLOW);
        x->daq_count = (uint16_t)daq;
        for (i = 0; i < daq; i++) {
            x->daq[i].odts.first = x->daq[i].odts.count = 0;
            x->daq[i].mode = x->daq[i].running = x->daq[i].selected = 0;
            x->daq[i].prescaler = x->daq[i].countdown = 1;
        }
        return ok(f, 1);
    }
    if (daq >= x->daq_count) return error(f, ERR_OUT_OF_RANGE);
    if (pid == ALLOC_ODT) {
        unsigned n = d[4];
        if (x->entry_count || x->daq[daq].odts.count) return error(f, ERR_SEQUENCE);
        if (n > (unsigned)(HSTV_XCP_MAX_ODT - x->odt_count)) return error(f, ERR_MEMORY_OVERFLOW);
        x->daq[daq].odts.first = x->odt_count;
        x->daq[daq].odts.count = (uint16_t)n;
        for (i = x->odt_count; i < x->odt_count + n; i++) x->odt[i].first = x->odt[i].count = 0;
        x->odt_count = (uint16_t)(x->odt_count + n);
        return ok(f, 1);
    }
    { /* ALLOC_ODT_ENTRY */
        unsigned odt = d[4], n = d[5];
        hstv_xcp_range_t *r;
        if (odt >= x->daq[daq].odts.count) return error(f, ERR_OUT_OF_RANGE);
        r = &x->odt[x->daq[daq].odts.first + odt];
        if (r->count) return error(f, ERR_SEQUENCE);
        if (n > (unsigned)(HSTV_XCP_MAX_ENTRY - x->entry_count)) return error(f, ERR_MEMORY_OVERFLOW);
        r->first = x->entry_count;
        r->count = (uint16_t)n;
        for (i = x->entry_count; i < x->entry_count + n; i++) x->entry[i].size = 0;
        x->entry_count = (uint16_t)(x->entry_count + n);
        return ok(f, 1);
    }
}

static int set_daq_ptr(hstv_xcp_t *x, const uint8_t *d, hstv_can_frame_t *f)
{
    unsigned daq = le16(&d[2]), odt = d[4], entry = d[5];
    x->ptr_valid = 0;
    if (daq >= x->daq_count || odt >= x->daq[daq].odts.count) return error(f, ERR_OUT_OF_RANGE);
    if (entry >= x->odt[x->daq[daq].odts.first + odt].count) return error(f, ERR_OUT_OF_RANGE);
    if (x->daq[daq].running) return error(f, ERR_DAQ_ACTIVE);
    x->ptr_daq = (uint16_t)daq;
    x->ptr_odt = (uint16_t)(x->daq[daq].odts.first + odt);
    x->ptr_entry = (uint16_t)entry;
    x->ptr_valid = 1;
    return ok(f, 1);
}

static int write_daq(hstv_ecu_t *e, const uint8_t *d, hstv_can_frame_t *f)
{
    hstv_xcp_t *x = &e->xcp;
    unsigned size = d[2];
    uint32_t address = le32(&d[4]);
    hstv_xcp_range_t *r;
    if (!x->ptr_valid) return error(f, ERR_SEQUENCE);
    if (d[1] != 0xFF || d[3] != 0) return error(f, ERR_OUT_OF_RANGE); /* no bits, no ext */
    if (size < 1 || size > 7) return error(f, ERR_OUT_OF_RANGE);
    if (reach(e, address, size, READ) == NULL) return error(f, ERR_ACCESS_DENIED);
    r = &x->odt[x->ptr_odt];
    x->entry[r->first + x->ptr_entry].address = address;
    x->entry[r->first + x->ptr_entry].size = (uint8_t)size;
    if (++x->ptr_entry >= r->count) x->ptr_valid = 0; /* the pointer ran off the ODT */
    return ok(f, 1);
}

static int set_daq_list_mode(hstv_xcp_t *x, const uint8_t *d, hstv_can_frame_t *f)
{
    unsigned daq = le16(&d[2]), event = le16(&d[4]), prescaler = d[6];
    if (daq >= x->daq_count) return error(f, ERR_OUT_OF_RANGE);
    if (event != 0 || prescaler < 1) return error(f, ERR_OUT_OF_RANGE); /* one event: the step */
    if (d[1] & MODE_UNSUPPORTED) return error(f, ERR_CMD_SYNTAX); /* STIM, PID_OFF, alt. */
    if (x->daq[daq].running) return error(f, ERR_DAQ_ACTIVE);
    x->daq[daq].mode = d[1];
    x->daq[daq].prescaler = x->daq[daq].countdown = (uint8_t)prescaler;
    return ok(f, 1);
}

static int start_stop_list(hstv_xcp_t *x, const uint8_t *d, hstv_can_frame_t *f)
{
    unsigned daq = le16(&d[2]), o;
    hstv_xcp_daq_t *l;
    if (daq >= x->daq_count || d[1] > 2) return error(f, ERR_OUT_OF_RANGE);
    l = &x->daq[daq];
    if (d[1] != 0) { /* start or select: every ODT filled and within a frame */
        if (l->odts.count == 0) return error(f, ERR_DAQ_CONFIG);
        for (o = l->odts.first; o < (unsigned)(l->odts.first + l->odts.count); o++) {
            unsigned i;
            for (i = 0; i < x->odt[o].count; i++)
                if (x->entry[x->odt[o].first + i].size == 0) return error(f, ERR_DAQ_CONFIG);
            if (odt_bytes(x, l, o) > 7) return error(f, ERR_DAQ_CONFIG);
        }
    }
    if (d[1] == 0) l->running = 0;
    if (d[1] == 1) {
        l->running = 1;
        l->countdown = 1;
    }
    if (d[1] == 2) l->selected = 1;
    f->data[1] = (uint8_t)l->odts.first; /* FIRST_PID */
    return ok(f, 2);
}

static int start_stop_synch(hstv_xcp_t *x, uint8_t mode, hstv_can_frame_t *f)
{
    int i;
    if (mode > 2) return error(f, ERR_OUT_OF_RANGE);
    for (i = 0; i < x->daq_count; i++) {
        if (mode == 0) x->daq[i].running = 0;
        if (mode != 0 && x->daq[i].selected) {
            x->daq[i].running = mode == 1;
            x->daq[i].countdown = 1;
        }
        if (mode != 0) x->daq[i].selected = 0;
    }
    if (mode == 1) x->timestamp = 0;
    return ok(f, 1);
}

/* the answer to one command in f (1), or nothing to send (0) */
static int command(hstv_ecu_t *e, const uint8_t *d, size_t len, hstv_can_frame_t *f)
{
    hstv_xcp_t *x = &e->xcp;
    static const uint8_t need[256] = {
        [CONNECT] = 2, [SET_MTA] = 8, [UPLOAD] = 2, [SHORT_UPLOAD] = 8, [DOWNLOAD] = 2,
        [DOWNLOAD_NEXT] = 2, [SHORT_DOWNLOAD] = 8, [GET_ID] = 2, [SET_DAQ_PTR] = 6,
        [WRITE_DAQ] = 8, [SET_DAQ_LIST_MODE] = 8, [START_STOP_DAQ_LIST] = 4,
        [START_STOP_SYNCH] = 2, [GET_DAQ_EVENT_INFO] = 4, [ALLOC_DAQ] = 4, [ALLOC_ODT] = 5,
        [ALLOC_ODT_ENTRY] = 6,
    };
    f->id = HSTV_XCP_RES_ID;
    if (len < 1) return 0;
    if (!x->connected && d[0] != CONNECT) return 0; /* a slave not connected is silent */
    if (len < (need[d[0]] ? need[d[0]] : 1u)) return error(f, ERR_CMD_SYNTAX);
    if (x->block_left && d[0] != DOWNLOAD_NEXT) x->block_left = 0; /* a block abandoned */
    memset(&f->data[1], 0, 7);
    switch (d[0]) {
    case CONNECT:
        x->connected = 1;
        f->data[1] = 0x01 | 0x04; /* resources: CAL/PAG, DAQ */
        f->data[2] = 0x80;        /* Intel, byte granularity, GET_COMM_MODE_INFO answers */
        f->data[3] = 8;           /* MAX_CTO */
        f->data[4] = 8;           /* MAX_DTO (word) */
        f->data[6] = 1;           /* protocol layer version */
        f->data[7] = 1;           /* transport layer version */
        return ok(f, 8);
    case DISCONNECT:
        x->connected = 0;
        daq_clear(x);
        return ok(f, 1);
    case GET_STATUS:
        f->data[1] = daq_running(x) ? 0x40 : 0x00; /* DAQ_RUNNING */
        return ok(f, 6);
    case SYNCH:
        return error(f, ERR_CMD_SYNCH);
    case GET_COMM_MODE_INFO:
        f->data[2] = 0x01; /* master block mode */
        f->data[4] = HSTV_XCP_MAX_BS;
        f->data[7] = 0x10; /* driver version 1.0 */
        return ok(f, 8);
    case GET_ID: {
        uint32_t n = d[1] == 1 ? 4u : 0u; /* 1: the A2L's name without its extension */
        put32(&f->data[4], n);
        x->mta = x->base + (uint32_t)offsetof(hstv_ecu_t, names);
        return ok(f, 8);
    }
    case SET_MTA:
        if (d[3] != 0) return error(f, ERR_OUT_OF_RANGE);
        x->mta = le32(&d[4]);
        return ok(f, 1);
    case UPLOAD:
        return transfer_up(e, x->mta, d[1], f);
    case SHORT_UPLOAD:
        if (d[3] != 0) return error(f, ERR_OUT_OF_RANGE);
        return transfer_up(e, le32(&d[4]), d[1], f);
    case DOWNLOAD:
        return download(e, d, len, f);
    case DOWNLOAD_NEXT:
        return download_next(e, d, len, f);
    case SHORT_DOWNLOAD: /* 8 + n bytes: fits classic CAN only with n = 0 */
        if (d[3] != 0 || d[1] < 1 || len < 8u + d[1]) return error(f, ERR_CMD_SYNTAX);
        x->mta = le32(&d[4]);
        return transfer_down(e, &d[8], d[1], f) ? 1 : ok(f, 1);
    case FREE_DAQ:
        daq_clear(x);
        return ok(f, 1);
    case ALLOC_DAQ:
    case ALLOC_ODT:
    case ALLOC_ODT_ENTRY:
        return alloc(x, d[0], d, f);
    case SET_DAQ_PTR:
        return set_daq_ptr(x, d, f);
    case WRITE_DAQ:
        return write_daq(e, d, f);
    case SET_DAQ_LIST_MODE:
        return set_daq_list_mode(x, d, f);
    case START_STOP_DAQ_LIST:
        return start_stop_list(x, d, f);
    case START_STOP_SYNCH:
        return start_stop_synch(x, d[1], f);
    case GET_DAQ_PROCESSOR_INFO:
        f->data[1] = 0x01 | 0x02 | 0x10; /* dynamic, prescaler, timestamps */
        f->data[2] = HSTV_XCP_MAX_DAQ;
        f->data[4] = 1; /* one event channel */
        return ok(f, 8);
    case GET_DAQ_RESOLUTION_INFO:
        f->data[1] = 1;
        f->data[2] = 7;
        f->data[3] = 1;
        f->data[4] = 7;
        f->data[5] = 0x60 | TIMESTAMP_BYTES; /* unit 1 ms, a word */
        f->data[6] = 10;                      /* ticks: one count is 10 ms */
        return ok(f, 8);
    case GET_DAQ_EVENT_INFO:
        if (le16(&d[2]) != 0) return error(f, ERR_OUT_OF_RANGE);
        f->data[1] = 0x04; /* DAQ */
        f->data[2] = 0xFF; /* any number of lists */
        f->data[3] = 9;    /* name length: "step_10ms" */
        f->data[4] = 10;   /* cycle */
        f->data[5] = 6;    /* unit 1 ms */
        x->mta = x->base + (uint32_t)offsetof(hstv_ecu_t, names) + 8u;
        return ok(f, 7);
    default:
        return error(f, ERR_CMD_UNKNOWN);
    }
}

void hstv_ecu_init(hstv_ecu_t *e, const hstv_calibration_t *cal, const hstv_config_t *cfg,
                   uint32_t base)
{
    static const char names[24] = "hstv\0\0\0\0step_10ms";
    hstv_task_init(&e->task, cal, cfg);
    e->page.cal = *cal;
    e->page.cfg = *cfg;
    memset(&e->signals, 0, sizeof e->signals);
    memcpy(e->names, names, sizeof names);
    memset(&e->xcp, 0, sizeof e->xcp);
    e->xcp.base = base;
}

int hstv_ecu_rx(hstv_ecu_t *e, uint32_t id, const uint8_t *data, size_t len,
                hstv_can_frame_t *out)
{
    unsigned long long before = e->task.controller.ticks;
    hstv_frame_t command_frame;
    int n = 0;
    if (id == HSTV_XCP_CMD_ID) return command(e, data, len, &out[0]);
    commit(e); /* a sensor frame: the next step, if any, sees the written page */
    if (hstv_task_rx(&e->task, id, data, len, &command_frame)) {
        out[0].id = HSTV_ECU_COMMAND_FRAME_ID;
        out[0].len = 8;
        memcpy(out[0].data, command_frame.data, 8);
        n = 1;
    }
    if (e->task.controller.ticks != before) { /* the controller stepped: the step event */
        refresh_signals(e);
        n += daq_event(e, &out[n]);
    }
    return n;
}

int hstv_ecu_10ms(hstv_ecu_t *e, hstv_can_frame_t *out)
{
    hstv_frame_t command_frame;
    if (!hstv_task_10ms(&e->task, &command_frame)) return 0;
    e->signals.safe_mode = 1;
    out[0].id = HSTV_ECU_COMMAND_FRAME_ID;
    out[0].len = 8;
    memcpy(out[0].data, command_frame.data, 8);
    return 1;
}
