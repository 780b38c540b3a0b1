package org.semgpbd.sunrise;

/**
 * The robot as the protocol layer needs it: a small interface with two implementations, the
 * real LBR iiwa through the KUKA RoboticsAPI ({@code org.semgpbd.sunrise.kuka.LbrRobot}) and a
 * simulated one for tests ({@code org.semgpbd.sunrise.sim.SimRobot}).
 *
 * <p>Units are the wire's: joints rad, torques N·m, forces N, Cartesian positions mm, KUKA
 * A, B, C in rad (R = Rz(A)·Ry(B)·Rx(C)). Frames are the tool frame (the flange until
 * {@link #setTool} attached one) in the robot base.
 *
 * <p>Threads: motions are started, run and stopped on the server's main loop only
 * ({@link #ptp}, the {@code start*} methods, {@link #servoCycle}, {@link #stopMotion},
 * {@link #handGuiding}, {@link #setTool}); the state getters, the {@code set*Target} methods
 * and {@link #cancelMotion} are called from the socket reader thread and must be thread-safe.
 */
public interface Robot {

    /** Number of joints (7 on the iiwa). */
    int jointCount();

    /** Measured joint angles (rad). */
    double[] jointPositions();

    /** The tool frame in the base: x, y, z (mm), A, B, C (rad). */
    double[] toolPose();

    /** External joint torques (N·m), the robot's estimate. */
    double[] externalJointTorques();

    /** Measured joint torques (N·m). */
    double[] measuredJointTorques();

    /** External force (N, 3) and moment (N·m, 3) at the tool frame, in the tool frame's orientation. */
    double[] toolWrench();

    /** External force (N, 3) and moment (N·m, 3) at the tool frame, in the base orientation. */
    double[] toolWrenchInBase();

    /** Attach a tool: the tool frame is {x, y, z (mm), A, B, C (rad)} in the flange frame. */
    void setTool(double[] xyzAbc) throws RobotException;

    /**
     * A point-to-point motion in joint space at {@code relVel} of the maximum joint speed;
     * blocks until it ends. Returns false when a torque condition stopped it (KST's
     * {@code interrupted}) or {@link #cancelMotion} ended it.
     */
    boolean ptp(double[] q, double relVel) throws RobotException;

    /** Start a joint-space servo motion holding the current joints (KST DirectServo). */
    void startJointServo() throws RobotException;

    /** Start a Cartesian servo motion of the tool frame holding the current pose. */
    void startCartesianServo() throws RobotException;

    /**
     * Start a servo motion of the tool frame under Cartesian impedance control, holding the
     * current pose: stiffness {@code k} (N/m ×3, N·m/rad ×3 about x, y, z), damping ratios
     * {@code zeta} (×6), null-space stiffness {@code kn} (N·m/rad).
     */
    void startImpedanceServo(double[] k, double[] zeta, double kn) throws RobotException;

    /** Start gravity compensation (hand guiding with zero stiffness). */
    void startGravityCompensation() throws RobotException;

    /** The joint servo's next destination (rad). */
    void setJointTarget(double[] q);

    /** The Cartesian servo's next destination (tool frame: mm, rad). */
    void setCartesianTarget(double[] frame);

    /** The impedance servo's next destination and gains; RobotException when refused. */
    void setImpedanceTarget(double[] frame, double[] k, double[] zeta) throws RobotException;

    /** One cycle of the running servo motion (the main loop calls it every ~1 ms). */
    void servoCycle() throws RobotException;

    /** End any servo or gravity-compensation motion and hold the current position. */
    void stopMotion();

    /** From any thread: end a blocking {@link #ptp} or {@link #handGuiding} at once. */
    void cancelMotion();

    /** A hand-guiding session; blocks until the operator ends it (or {@link #cancelMotion}). */
    void handGuiding() throws RobotException;
}
