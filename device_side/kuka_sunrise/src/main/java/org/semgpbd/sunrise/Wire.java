package org.semgpbd.sunrise;

import java.util.regex.Pattern;

/**
 * Number formatting and strict parsing of the KST text protocol (docs/protocols/kuka-sunrise.md):
 * numbers are written with {@link Double#toString(double)}, each followed by {@code _}.
 */
public final class Wire {
    private Wire() {
    }

    private static final Pattern NUMBER = Pattern.compile("-?[0-9]+(\\.[0-9]+)?([eE][-+]?[0-9]{1,3})?");

    /** {@code v1_v2_…_} with Double.toString. */
    public static String numbers(double[] values) {
        StringBuilder b = new StringBuilder(values.length * 12);
        for (double v : values) {
            b.append(Double.toString(v)).append('_');
        }
        return b.toString();
    }

    /** Concatenation of arrays (for the state line). */
    public static double[] concat(double[]... parts) {
        int n = 0;
        for (double[] p : parts) {
            n += p.length;
        }
        double[] out = new double[n];
        int i = 0;
        for (double[] p : parts) {
            System.arraycopy(p, 0, out, i, p.length);
            i += p.length;
        }
        return out;
    }

    /**
     * The numbers of a command line {@code name_v1_…_vn_}: exactly {@code n} finite numbers,
     * each followed by {@code _} (the trailing one may be missing, as KST clients send both).
     */
    public static double[] arguments(String line, int n) throws BadLine {
        int i = line.indexOf('_');
        if (i < 0) {
            throw new BadLine("no arguments in " + clip(line));
        }
        String body = line.substring(i + 1);
        if (body.endsWith("_")) {
            body = body.substring(0, body.length() - 1);
        }
        String[] tokens = body.isEmpty() ? new String[0] : body.split("_", -1);
        if (tokens.length != n) {
            throw new BadLine("expected " + n + " numbers, got " + tokens.length + " in " + clip(line));
        }
        double[] out = new double[n];
        for (int k = 0; k < n; k++) {
            out[k] = number(tokens[k]);
        }
        return out;
    }

    /** One number as the protocol writes it; BadLine for NaN, Infinity, hex, spaces, overflow. */
    public static double number(String token) throws BadLine {
        if (token.length() > 32 || !NUMBER.matcher(token).matches()) {
            throw new BadLine("not a number: " + clip(token));
        }
        double v = Double.parseDouble(token);
        if (Double.isNaN(v) || Double.isInfinite(v)) {
            throw new BadLine("number out of range: " + clip(token));
        }
        return v;
    }

    private static String clip(String s) {
        return s.length() > 60 ? s.substring(0, 60) + "…" : s;
    }

    /** A malformed command line (answered {@code nak}). */
    public static final class BadLine extends Exception {
        private static final long serialVersionUID = 1L;

        public BadLine(String message) {
            super(message);
        }
    }
}
