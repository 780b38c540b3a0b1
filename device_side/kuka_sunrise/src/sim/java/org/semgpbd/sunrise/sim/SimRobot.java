package org.semgpbd.sunrise.sim;

import org.semgpbd.sunrise.Frames;
import org.semgpbd.sunrise.Robot;
import org.semgpbd.sunrise.RobotException;

/**
 * A simulated LBR iiwa 7 R800 for tests: positions only, no kinematics and no physics (those
 * stay in the Python emulator, hil_fixtures/kuka_sunrise.py). The joint state and the flange
 * pose are independent: a PTP moves the joints (in real time, at the commanded share of the
 * iiwa's joint speeds), a servo target is taken at once. Torques and forces are zero.
 */
public final class SimRobot implements Robot {
    /** iiwa 7 R800 joint limits (rad): ±170, ±120, ±170, ±120, ±170, ±120, ±175°. */
    static final double[] LIMITS = rad(170, 120, 170, 120, 170, 120, 175);
    /** iiwa 7 R800 joint speed limits (rad/s): 98, 98, 100, 130, 140, 180, 180°/s. */
    static final double[] VMAX = rad(98, 98, 100, 130, 140, 180, 180);
    private double[] q = rad(0, 20, 0, -70, 0, 90, 0);   // KST's start position
    private double[] flange = {500.0, 0.0, 450.0, 0.0, 0.0, Math.PI};   // tool axis down
    private double[] tool = {0, 0, 0, 0, 0, 0};
    private volatile boolean cancel;
    private final double handGuidingSeconds;

    /** @param handGuidingSeconds how long a {@code handGuiding} session lasts */
    public SimRobot(double handGuidingSeconds) {
        this.handGuidingSeconds = handGuidingSeconds;
    }

    private static double[] rad(double... deg) {
        double[] out = new double[deg.length];
        for (int i = 0; i < deg.length; i++) {
            out[i] = Math.toRadians(deg[i]);
        }
        return out;
    }

    public int jointCount() {
        return 7;
    }

    public synchronized double[] jointPositions() {
        return q.clone();
    }

    public synchronized double[] toolPose() {
        return Frames.compose(flange, tool);
    }

    public double[] externalJointTorques() {
        return new double[7];
    }

    public double[] measuredJointTorques() {
        return new double[7];
    }

    public double[] toolWrench() {
        return new double[6];
    }

    public double[] toolWrenchInBase() {
        return new double[6];
    }

    public synchronized void setTool(double[] xyzAbc) throws RobotException {
        double d = Math.sqrt(xyzAbc[0] * xyzAbc[0] + xyzAbc[1] * xyzAbc[1] + xyzAbc[2] * xyzAbc[2]);
        if (!(d <= 1000.0)) {
            throw new RobotException("tool farther than 1 m from the flange");
        }
        tool = xyzAbc.clone();
    }

    public boolean ptp(double[] goal, double relVel) throws RobotException {
        for (int i = 0; i < 7; i++) {
            if (!(Math.abs(goal[i]) <= LIMITS[i])) {
                throw new RobotException("joint " + (i + 1) + " target outside its limit");
            }
        }
        double[] q0 = jointPositions();
        double dur = 0.1;
        for (int i = 0; i < 7; i++) {
            dur = Math.max(dur, Math.abs(goal[i] - q0[i]) / (relVel * VMAX[i]));
        }
        cancel = false;
        long t0 = System.nanoTime();
        while (true) {
            double a = Math.min(1.0, (System.nanoTime() - t0) * 1e-9 / dur);
            double s = 0.5 - 0.5 * Math.cos(Math.PI * a);
            synchronized (this) {
                for (int i = 0; i < 7; i++) {
                    q[i] = q0[i] + s * (goal[i] - q0[i]);
                }
            }
            if (a >= 1.0) {
                return true;
            }
            if (cancel) {
                return false;
            }
            sleep(5);
        }
    }

    public void startJointServo() {
    }

    public void startCartesianServo() {
    }

    public void startImpedanceServo(double[] k, double[] zeta, double kn) {
    }

    public void startGravityCompensation() {
    }

    public synchronized void setJointTarget(double[] target) {
        for (int i = 0; i < 7; i++) {
            q[i] = Math.max(-LIMITS[i], Math.min(LIMITS[i], target[i]));
        }
    }

    public synchronized void setCartesianTarget(double[] frame) {
        flange = Frames.compose(frame, Frames.inverse(tool));
    }

    public synchronized void setImpedanceTarget(double[] frame, double[] k, double[] zeta) {
        setCartesianTarget(frame);   // the distance to the tool is the protocol layer's check (both robots)
    }

    public void servoCycle() {
    }

    public void stopMotion() {
    }

    public void cancelMotion() {
        cancel = true;
    }

    public void handGuiding() {
        cancel = false;
        long end = System.nanoTime() + (long) (handGuidingSeconds * 1e9);
        while (!cancel && System.nanoTime() < end) {
            sleep(5);
        }
    }

    private static void sleep(long ms) {
        try {
            Thread.sleep(ms);
        } catch (InterruptedException e) {
            Thread.currentThread().interrupt();
        }
    }
}
