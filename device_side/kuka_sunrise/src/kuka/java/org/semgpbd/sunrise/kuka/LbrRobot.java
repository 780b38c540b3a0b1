package org.semgpbd.sunrise.kuka;

import java.util.concurrent.TimeUnit;

import org.semgpbd.sunrise.Robot;
import org.semgpbd.sunrise.RobotException;

import com.kuka.connectivity.motionModel.directServo.DirectServo;
import com.kuka.connectivity.motionModel.directServo.IDirectServoRuntime;
import com.kuka.connectivity.motionModel.smartServo.ISmartServoRuntime;
import com.kuka.connectivity.motionModel.smartServo.ServoMotion;
import com.kuka.connectivity.motionModel.smartServo.SmartServo;
import com.kuka.roboticsAPI.deviceModel.JointPosition;
import com.kuka.roboticsAPI.deviceModel.LBR;
import com.kuka.roboticsAPI.geometricModel.CartDOF;
import com.kuka.roboticsAPI.geometricModel.Frame;
import com.kuka.roboticsAPI.geometricModel.LoadData;
import com.kuka.roboticsAPI.geometricModel.ObjectFrame;
import com.kuka.roboticsAPI.geometricModel.Tool;
import com.kuka.roboticsAPI.geometricModel.World;
import com.kuka.roboticsAPI.geometricModel.math.Vector;
import com.kuka.roboticsAPI.geometricModel.math.XyzAbcTransformation;
import com.kuka.roboticsAPI.motionModel.BasicMotions;
import com.kuka.roboticsAPI.motionModel.HRCMotions;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;
import com.kuka.roboticsAPI.motionModel.PositionHold;
import com.kuka.roboticsAPI.motionModel.controlModeModel.CartesianImpedanceControlMode;
import com.kuka.roboticsAPI.sensorModel.ForceSensorData;

/**
 * The LBR iiwa through the KUKA RoboticsAPI (Sunrise.OS). Compiled in CI against the stub in
 * {@code stubs/} (signatures from the public KST server's usage); every call marked
 * {@code [verify]} there must be checked on the real controller (README.md).
 *
 * <p>Motions: joint servo and Cartesian servo are {@code DirectServo} motions (as KST);
 * the impedance servo is a {@code SmartServo} under a {@code CartesianImpedanceControlMode}
 * moved by the tool frame; gravity compensation is a {@code PositionHold} under a zero-stiffness
 * impedance mode; PTP is {@code ptp(q).setJointVelocityRel(v)}; hand guiding is
 * {@code HRCMotions.handGuiding()} (needs the enabling device at the flange).
 */
public final class LbrRobot implements Robot {
    /** PTP arrival clearance per joint (rad), as KST: 0.1°. */
    static final double ARRIVAL_CLEARANCE = 0.1 * Math.PI / 180.0;
    static final double MIN_TRAJECTORY_TIME_S = 40e-3;

    private final LBR lbr;
    private final double toolMassKg;
    private final double[] toolComMm;
    private volatile Tool tool;

    private DirectServo directServo;
    private IDirectServoRuntime directRuntime;
    private SmartServo smartServo;
    private ISmartServoRuntime smartRuntime;
    private CartesianImpedanceControlMode cim;
    private IMotionContainer heldMotion;            // gravity compensation
    private volatile IMotionContainer blocking;     // a PTP or hand guiding under way
    private Frame destination;                      // the Cartesian servos' destination frame

    private final Object targets = new Object();
    private double[] jointTarget;
    private double[] frameTarget;
    private double[] gains;                         // k ×6, zeta ×6 of the next cycle (null: unchanged)

    /**
     * @param lbr the robot ({@code getContext().getDeviceFromType(LBR.class)})
     * @param toolMassKg the tool's mass (the WSG 50 with fingers: [verify] on the scale)
     * @param toolComMm the tool's centre of mass in the flange frame (mm) [verify]
     */
    public LbrRobot(LBR lbr, double toolMassKg, double[] toolComMm) {
        this.lbr = lbr;
        this.toolMassKg = toolMassKg;
        this.toolComMm = toolComMm.clone();
        attach(new double[6]);
    }

    private void attach(double[] xyzAbc) {
        LoadData load = new LoadData();
        load.setMass(toolMassKg);
        load.setCenterOfMass(toolComMm[0], toolComMm[1], toolComMm[2]);
        Tool t = new Tool("semgpbdTool", load);
        ObjectFrame tcp = t.addChildFrame("semgpbdTool(TCP)",
                XyzAbcTransformation.ofRad(xyzAbc[0], xyzAbc[1], xyzAbc[2], xyzAbc[3], xyzAbc[4], xyzAbc[5]));
        t.setDefaultMotionFrame(tcp);
        Tool old = tool;
        if (old != null) {
            old.detach();
        }
        t.attachTo(lbr.getFlange());
        tool = t;
    }

    private ObjectFrame tcp() {
        return tool.getDefaultMotionFrame();
    }

    public int jointCount() {
        return lbr.getJointCount();
    }

    public double[] jointPositions() {
        JointPosition q = lbr.getCurrentJointPosition();
        double[] out = new double[q.getAxisCount()];
        for (int i = 0; i < out.length; i++) {
            out[i] = q.get(i);
        }
        return out;
    }

    public double[] toolPose() {
        return frame(lbr.getCurrentCartesianPosition(tcp()));
    }

    private static double[] frame(Frame f) {
        return new double[] {f.getX(), f.getY(), f.getZ(), f.getAlphaRad(), f.getBetaRad(), f.getGammaRad()};
    }

    public double[] externalJointTorques() {
        return lbr.getExternalTorque().getTorqueValues();
    }

    public double[] measuredJointTorques() {
        return lbr.getMeasuredTorque().getTorqueValues();
    }

    public double[] toolWrench() {
        return wrench(lbr.getExternalForceTorque(tcp()));
    }

    public double[] toolWrenchInBase() {
        return wrench(lbr.getExternalForceTorque(tcp(), World.Current.getRootFrame()));
    }

    private static double[] wrench(ForceSensorData d) {
        Vector f = d.getForce();
        Vector m = d.getTorque();
        return new double[] {f.getX(), f.getY(), f.getZ(), m.getX(), m.getY(), m.getZ()};
    }

    public void setTool(double[] xyzAbc) throws RobotException {
        if (directRuntime != null || smartRuntime != null || heldMotion != null) {
            throw new RobotException("a motion runs: stop it before changing the tool");
        }
        attach(xyzAbc);
    }

    public boolean ptp(double[] q, double relVel) throws RobotException {
        IMotionContainer m = tcp().moveAsync(BasicMotions.ptp(q[0], q[1], q[2], q[3], q[4], q[5], q[6]).setJointVelocityRel(relVel));
        blocking = m;
        try {
            m.await();
        } catch (RuntimeException e) {
            throw new RobotException("PTP failed: " + e.getMessage(), e);
        } finally {
            blocking = null;
        }
        double[] now = jointPositions();
        for (int i = 0; i < q.length; i++) {
            if (Math.abs(now[i] - q[i]) > ARRIVAL_CLEARANCE) {
                return false;               // stopped short: interrupted (KST's test)
            }
        }
        return true;
    }

    public void startJointServo() {
        JointPosition start = new JointPosition(lbr.getCurrentJointPosition());
        synchronized (targets) {
            jointTarget = jointPositions();
        }
        directServo = new DirectServo(start);
        directServo.setMinimumTrajectoryExecutionTime(MIN_TRAJECTORY_TIME_S);
        lbr.moveAsync(directServo);
        directRuntime = directServo.getRuntime();
    }

    public void startCartesianServo() {
        directServo = new DirectServo(new JointPosition(lbr.getCurrentJointPosition()));
        directServo.setMinimumTrajectoryExecutionTime(MIN_TRAJECTORY_TIME_S);
        tool.moveAsync(directServo);
        directRuntime = directServo.getRuntime();
        Frame now = directRuntime.getCurrentCartesianDestination(tcp());
        destination = now.copyWithRedundancy();
        synchronized (targets) {
            frameTarget = frame(now);
        }
    }

    private static void parametrize(CartesianImpedanceControlMode mode, double[] k, double[] zeta) {
        CartDOF[] dofs = {CartDOF.X, CartDOF.Y, CartDOF.Z, CartDOF.C, CartDOF.B, CartDOF.A};   // rx→C, ry→B, rz→A
        for (int i = 0; i < 6; i++) {
            mode.parametrize(dofs[i]).setStiffness(k[i]).setDamping(zeta[i]);
        }
    }

    public void startImpedanceServo(double[] k, double[] zeta, double kn) throws RobotException {
        if (!ServoMotion.validateForImpedanceMode(lbr)) {
            throw new RobotException("the load data do not validate for impedance control");
        }
        cim = new CartesianImpedanceControlMode();
        parametrize(cim, k, zeta);
        cim.setNullSpaceStiffness(kn);
        smartServo = new SmartServo(new JointPosition(lbr.getCurrentJointPosition()));
        smartServo.setMinimumTrajectoryExecutionTime(MIN_TRAJECTORY_TIME_S);
        tcp().moveAsync(smartServo.setMode(cim));
        smartRuntime = smartServo.getRuntime();
        Frame now = lbr.getCurrentCartesianPosition(tcp());
        destination = now.copyWithRedundancy();
        synchronized (targets) {
            frameTarget = frame(now);
            gains = null;
        }
    }

    public void startGravityCompensation() {
        CartesianImpedanceControlMode zero = new CartesianImpedanceControlMode();
        zero.parametrize(CartDOF.TRANSL).setStiffness(0.0);
        zero.parametrize(CartDOF.ROT).setStiffness(0.0);
        zero.setNullSpaceStiffness(0.0);
        heldMotion = tcp().moveAsync(new PositionHold(zero, -1, TimeUnit.SECONDS));
    }

    public void setJointTarget(double[] q) {
        synchronized (targets) {
            jointTarget = q.clone();
        }
    }

    public void setCartesianTarget(double[] f) {
        synchronized (targets) {
            frameTarget = f.clone();
        }
    }

    public void setImpedanceTarget(double[] f, double[] k, double[] zeta) {
        synchronized (targets) {
            frameTarget = f.clone();
            double[] g = new double[12];
            System.arraycopy(k, 0, g, 0, 6);
            System.arraycopy(zeta, 0, g, 6, 6);
            gains = g;
        }
    }

    public void servoCycle() throws RobotException {
        double[] q;
        double[] f;
        double[] g;
        synchronized (targets) {
            q = jointTarget;
            f = frameTarget;
            g = gains;
            gains = null;
        }
        try {
            if (smartRuntime != null) {
                if (g != null) {
                    double[] k = new double[6];
                    double[] z = new double[6];
                    System.arraycopy(g, 0, k, 0, 6);
                    System.arraycopy(g, 6, z, 0, 6);
                    parametrize(cim, k, z);
                    smartRuntime.changeControlModeSettings(cim);
                }
                smartRuntime.setDestination(toFrame(f));
            } else if (directRuntime != null && directServo != null && destination != null && f != null) {
                directRuntime.setDestination(toFrame(f));
            } else if (directRuntime != null && q != null) {
                JointPosition d = new JointPosition(lbr.getJointCount());
                for (int i = 0; i < q.length; i++) {
                    d.set(i, q[i]);
                }
                directRuntime.setDestination(d);
            }
        } catch (RuntimeException e) {
            throw new RobotException("servo cycle failed: " + e.getMessage(), e);
        }
    }

    private Frame toFrame(double[] f) {
        Frame d = destination;
        d.setX(f[0]);
        d.setY(f[1]);
        d.setZ(f[2]);
        d.setAlphaRad(f[3]);
        d.setBetaRad(f[4]);
        d.setGammaRad(f[5]);
        return d;
    }

    public void stopMotion() {
        try {
            if (directRuntime != null) {
                directRuntime.stopMotion();
            }
            if (smartRuntime != null) {
                smartRuntime.stopMotion();
            }
            if (heldMotion != null) {
                heldMotion.cancel();
            }
        } catch (RuntimeException e) {
            // already ended: the robot holds position either way
        } finally {
            directRuntime = null;
            directServo = null;
            smartRuntime = null;
            smartServo = null;
            heldMotion = null;
            destination = null;
            synchronized (targets) {
                jointTarget = null;
                frameTarget = null;
                gains = null;
            }
        }
    }

    public void cancelMotion() {
        IMotionContainer m = blocking;
        if (m != null) {
            m.cancel();
        }
    }

    public void handGuiding() throws RobotException {
        IMotionContainer m = lbr.moveAsync(HRCMotions.handGuiding());
        blocking = m;
        try {
            m.await();
        } catch (RuntimeException e) {
            throw new RobotException("hand guiding failed: " + e.getMessage(), e);
        } finally {
            blocking = null;
        }
    }
}
