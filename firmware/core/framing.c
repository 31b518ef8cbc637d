#include "framing.h"
#include <string.h>
#include "cobs.h"
#include "crc16.h"
#include "terresoro.pb.h"

void frame_rx_init(frame_rx_t *rx)
{
    rx->len = 0;
    rx->overflow = 0;
}

bool frame_rx_byte(frame_rx_t *rx, uint8_t b)
{
    if (b == 0) return rx->len > 0 || rx->overflow;
    if (rx->len < TSR_RX_BUF) rx->buf[rx->len++] = b;
    else rx->overflow = 1;
    return false;
}

bool frame_open(frame_rx_t *rx, frame_t *out, fw_error_t *err)
{
    uint16_t encoded = rx->len;
    uint8_t overflow = rx->overflow;
    long n;
    frame_rx_init(rx); /* the buffer keeps its bytes: the message is read from it below */
    if (overflow) FW_RETURN_ERROR(err, terresoro_Error_ERROR_FRAME_TOO_LONG, TSR_RX_BUF);
    n = cobs_decode_inplace(rx->buf, encoded);
    if (n < 0) FW_RETURN_ERROR(err, terresoro_Error_ERROR_UNDECODABLE, 0);
    if (n > (long)FRAME_MAX_MESSAGE + 2)
        FW_RETURN_ERROR(err, terresoro_Error_ERROR_FRAME_TOO_LONG, TSR_RX_BUF);
    if (n < 2) FW_RETURN_ERROR(err, terresoro_Error_ERROR_BAD_CRC, 0);
    out->msg = rx->buf;
    out->len = (size_t)n - 2;
    out->crc = (uint16_t)(rx->buf[n - 2] | (rx->buf[n - 1] << 8));
    if (out->crc != crc16_ccitt_false(out->msg, out->len))
        FW_RETURN_ERROR(err, terresoro_Error_ERROR_BAD_CRC, 0);
    return true;
}

static void hal_sink(void *ctx, const uint8_t *data, size_t len)
{
    const fw_hal_t *hal = (const fw_hal_t *)ctx;
    hal->write(hal->ctx, data, len);
}

void frame_send(const fw_hal_t *hal, uint8_t *msg, size_t len)
{
    static const uint8_t delimiter = 0;
    uint16_t crc = crc16_ccitt_false(msg, len);
    msg[len] = (uint8_t)(crc & 0xFF);
    msg[len + 1] = (uint8_t)(crc >> 8);
    cobs_encode_to(msg, len + 2, hal_sink, (void *)hal);
    hal->write(hal->ctx, &delimiter, 1);
}

size_t fw_frame(const uint8_t *msg, size_t len, uint8_t *out, size_t cap)
{
    /* Tools and tests only (the board never calls it, so its buffer costs no RAM there). */
    uint8_t tmp[TSR_RX_BUF + 2];
    uint16_t crc;
    size_t n;
    if (len > TSR_RX_BUF) return 0;
    if (len) memcpy(tmp, msg, len); /* an empty message may come with msg == NULL (UBSan) */
    crc = crc16_ccitt_false(tmp, len);
    tmp[len] = (uint8_t)(crc & 0xFF);
    tmp[len + 1] = (uint8_t)(crc >> 8);
    n = cobs_encode(tmp, len + 2, out, cap);
    if (n == 0 || n + 1 > cap) return 0;
    out[n] = 0;
    return n + 1;
}
