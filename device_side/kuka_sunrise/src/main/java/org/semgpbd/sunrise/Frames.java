package org.semgpbd.sunrise;

/**
 * KUKA frames {x, y, z (mm), A, B, C (rad)} with R = Rz(A)·Ry(B)·Rx(C): composition and
 * inversion (the simulated robot's tool frame; the real one leaves this to the RoboticsAPI).
 */
public final class Frames {
    private Frames() {
    }

    public static double[][] rotation(double a, double b, double c) {
        double ca = Math.cos(a), sa = Math.sin(a), cb = Math.cos(b), sb = Math.sin(b);
        double cc = Math.cos(c), sc = Math.sin(c);
        return new double[][] {
            {ca * cb, ca * sb * sc - sa * cc, ca * sb * cc + sa * sc},
            {sa * cb, sa * sb * sc + ca * cc, sa * sb * cc - ca * sc},
            {-sb, cb * sc, cb * cc}};
    }

    public static double[] abc(double[][] r) {
        double b = Math.atan2(-r[2][0], Math.hypot(r[0][0], r[1][0]));
        double a = Math.atan2(r[1][0], r[0][0]);
        double c = Math.atan2(r[2][1], r[2][2]);
        return new double[] {a, b, c};
    }

    /** base_T_child = base_T_parent · parent_T_child. */
    public static double[] compose(double[] parent, double[] child) {
        double[][] rp = rotation(parent[3], parent[4], parent[5]);
        double[][] rc = rotation(child[3], child[4], child[5]);
        double[][] r = new double[3][3];
        double[] p = new double[3];
        for (int i = 0; i < 3; i++) {
            p[i] = parent[i];
            for (int j = 0; j < 3; j++) {
                p[i] += rp[i][j] * child[j];
                for (int k = 0; k < 3; k++) {
                    r[i][j] += rp[i][k] * rc[k][j];
                }
            }
        }
        double[] e = abc(r);
        return new double[] {p[0], p[1], p[2], e[0], e[1], e[2]};
    }

    public static double[] inverse(double[] f) {
        double[][] r = rotation(f[3], f[4], f[5]);
        double[][] rt = new double[3][3];
        double[] p = new double[3];
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) {
                rt[i][j] = r[j][i];
                p[i] -= r[j][i] * f[j];
            }
        }
        double[] e = abc(rt);
        return new double[] {p[0], p[1], p[2], e[0], e[1], e[2]};
    }

    /** Rotate a 3-vector given in the base into the frame's orientation: Rᵀ v. */
    public static double[] intoFrame(double[] f, double[] v) {
        double[][] r = rotation(f[3], f[4], f[5]);
        double[] out = new double[3];
        for (int i = 0; i < 3; i++) {
            for (int j = 0; j < 3; j++) {
                out[i] += r[j][i] * v[j];
            }
        }
        return out;
    }
}
