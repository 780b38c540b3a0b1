package org.semgpbd.sunrise;

import java.io.IOException;
import java.io.InputStream;

/**
 * Lines from a byte stream, ended by LF, CRLF or a bare CR, as {@code java.util.Scanner.nextLine}
 * (the KST server's reader) takes them. ASCII only; a line longer than {@code maxLine} bytes is
 * thrown away up to its end and reported as {@link #OVERLONG}.
 */
public final class LineSplitter {
    /** Returned instead of an over-long or non-ASCII line (the server ignores it). */
    public static final String OVERLONG = "\u0000overlong";

    private final InputStream in;
    private final int maxLine;
    private final byte[] buf = new byte[4096];
    private int pos;
    private int len;
    private boolean afterCr;

    public LineSplitter(InputStream in, int maxLine) {
        this.in = in;
        this.maxLine = maxLine;
    }

    private int next() throws IOException {
        if (pos == len) {
            len = in.read(buf, 0, buf.length);
            pos = 0;
            if (len <= 0) {
                len = 0;
                return -1;
            }
        }
        return buf[pos++] & 0xff;
    }

    /** The next line without its end, or null at the end of the stream. */
    public String readLine() throws IOException {
        StringBuilder b = new StringBuilder();
        boolean bad = false;
        while (true) {
            int c = next();
            if (c < 0) {
                return null;        // a partial last line is dropped: the client left
            }
            if (afterCr) {
                afterCr = false;
                if (c == '\n') {
                    continue;       // the LF of a CRLF
                }
            }
            if (c == '\n' || c == '\r') {
                afterCr = c == '\r';
                return bad ? OVERLONG : b.toString();
            }
            if (c < 0x20 || c > 0x7e || b.length() >= maxLine) {
                bad = true;
            } else if (!bad) {
                b.append((char) c);
            }
        }
    }
}
