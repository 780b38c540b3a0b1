package org.semgpbd.sunrise;

import java.io.IOException;
import java.io.OutputStream;
import java.net.InetAddress;
import java.net.InetSocketAddress;
import java.net.ServerSocket;
import java.net.Socket;
import java.nio.charset.StandardCharsets;
import java.util.concurrent.Callable;
import java.util.concurrent.ExecutionException;
import java.util.concurrent.FutureTask;
import java.util.concurrent.LinkedBlockingQueue;
import java.util.concurrent.TimeUnit;
import java.util.concurrent.TimeoutException;
import java.util.concurrent.atomic.AtomicBoolean;

/**
 * The KST text protocol (KST 1.7 LTS reply and thread rules) plus the semgpbd {@code sg}
 * extensions, served on one TCP port to one client, over a {@link Robot}.
 *
 * <p>Two threads, as in the KST server (docs/protocols/kuka-sunrise.md):
 * <ul>
 * <li>the <b>socket reader</b> reads every line and answers, in every mode: {@code jf_},
 * {@code end}, {@code jp*}, {@code vel*}, {@code cArtixanPosition*},
 * {@code stopDirectServoJoints}, {@code DcSe*}, {@code getJointsPositions},
 * {@code blueOn/Off}, {@code pin*on/off}, {@code getPin*} and every {@code sg} command. The
 * {@code sg} commands that start or stop a motion ({@code sgTcp}, {@code sgCiStart},
 * {@code sgCiStop}, {@code sgGcOn}, {@code sgGcOff}) and {@code stopDirectServoJoints} hand
 * the motion change to the main loop and wait for it at most {@link #MAIN_WAIT_MS} ms
 * ({@code nak} when it does not come); {@code sgCiStart} and {@code sgGcOn} first end a PTP or
 * hand-guiding session under way, which then sends no last ack (as the Python emulator);</li>
 * <li>the <b>main loop</b> ({@link #runMainLoop}) owns every motion and handles {@code TFtrans_},
 * {@code startDirectServoJoints}, {@code stDcEEf_}, {@code handGuiding}, {@code doPTPinJS},
 * {@code jRelVel_}, {@code Torques_*}, {@code Eef_*}. While it is busy (a servo mode, gravity
 * compensation, a PTP, hand guiding, or another of these commands) these are not answered,
 * like KST. KST main-loop commands this server does not implement
 * ({@code startSmartImpedneceJoints}, {@code doPTPinCS*}, {@code stVelDcJoint_} …) answer
 * {@code nak}.</li>
 * </ul>
 * Unknown commands get no reply. Numbers are written with {@link Double#toString}, each
 * followed by {@code _}. One client at a time: a second connection is closed at once. When the
 * client leaves, every motion is stopped, the robot holds position and the server accepts the
 * next client; {@code end} does the same and then ends the server (KST: ends the application).
 */
public final class ProtocolServer {

    /** What the server runs. */
    public enum Mode {
        IDLE, JOINT_SERVO, CART_SERVO, CI, GC, PTP, HAND_GUIDING;

        boolean servo() {
            return this == JOINT_SERVO || this == CART_SERVO || this == CI || this == GC;
        }
    }

    /** Told about every command line before its reply goes out (tests, the smartPAD log). */
    public interface Listener {
        void command(String name, double[] values, String reply, Mode mode);
    }

    public static final int DEFAULT_PORT = 30001;
    public static final int EXTENSION_VERSION = 1;
    public static final int MAX_LINE = 2048;
    /** Longest wait of the reader for a motion change on the main loop (ms). */
    public static final long MAIN_WAIT_MS = 2000;
    public static final double TRANSLATIONAL_STIFFNESS_MAX = 5000.0;
    public static final double ROTATIONAL_STIFFNESS_MAX = 300.0;
    public static final double DAMPING_RATIO_MIN = 0.1;
    public static final double DAMPING_RATIO_MAX = 1.0;
    public static final double NULL_STIFFNESS_MAX = 100.0;
    public static final double TCP_MAX_MM = 1000.0;
    /** Farthest {@code sgCi} target from the measured tool pose (mm), as the Python emulator: a
     *  farther one is {@code nak} (at 5000 N/m a 200 mm jump already commands 1000 N). */
    public static final double MAX_TARGET_MM = 200.0;

    private static final String DONE = "done\n";
    private static final String NAK = "nak\n";

    private final Robot robot;
    private final int requestedPort;
    private final InetAddress bindAddress;
    private final Listener listener;
    private final LinkedBlockingQueue<FutureTask<String>> tasks = new LinkedBlockingQueue<FutureTask<String>>();
    private final AtomicBoolean mainFree = new AtomicBoolean(true);
    private final Object sendLock = new Object();
    private volatile Mode mode = Mode.IDLE;
    private volatile boolean running;
    private volatile ServerSocket server;
    private volatile Socket client;
    private volatile OutputStream out;
    private volatile double relVel = 0.2;
    private volatile double[] ptpTarget;
    private volatile double[] eefTarget;
    private volatile int refused;
    /** A PTP or hand guiding was ended by sgCiStart/sgGcOn: it sends no last ack. */
    private volatile boolean superseded;

    /**
     * @param robot the robot
     * @param port TCP port (0: any free one, see {@link #port()})
     * @param bindAddress the interface to listen on (null: all)
     * @param listener told about every command (may be null)
     */
    public ProtocolServer(Robot robot, int port, InetAddress bindAddress, Listener listener) {
        this.robot = robot;
        this.requestedPort = port;
        this.bindAddress = bindAddress;
        this.listener = listener;
    }

    /** Listen and start the accepting thread; returns the port. */
    public int start() throws IOException {
        ServerSocket s = new ServerSocket();
        s.setReuseAddress(true);
        s.bind(new InetSocketAddress(bindAddress, requestedPort), 2);
        server = s;
        running = true;
        Thread t = new Thread(new Runnable() {
            public void run() {
                acceptLoop();
            }
        }, "semgpbd-sunrise-accept");
        t.setDaemon(true);
        t.start();
        return s.getLocalPort();
    }

    public int port() {
        ServerSocket s = server;
        return s == null ? -1 : s.getLocalPort();
    }

    public Mode mode() {
        return mode;
    }

    public boolean running() {
        return running;
    }

    /** Connections refused because a client was connected. */
    public int refusedConnections() {
        return refused;
    }

    /** End the server: the main loop returns after stopping every motion. */
    public void stop() {
        running = false;
        robot.cancelMotion();
        closeQuietly(client);
        ServerSocket s = server;
        if (s != null) {
            try {
                s.close();
            } catch (IOException e) {
                // closing anyway
            }
        }
    }

    // -- the main loop ------------------------------------------------------------------
    /** Run motions until {@link #stop()} (call it on the application's thread). */
    public void runMainLoop() {
        try {
            while (running) {
                FutureTask<String> t;
                try {
                    t = tasks.poll(mode.servo() ? 1 : 20, TimeUnit.MILLISECONDS);
                } catch (InterruptedException e) {
                    break;
                }
                if (t != null) {
                    t.run();
                    if (mode == Mode.IDLE) {
                        mainFree.set(true);
                    }
                }
                Mode m = mode;
                if (m == Mode.JOINT_SERVO || m == Mode.CART_SERVO || m == Mode.CI) {
                    try {
                        robot.servoCycle();
                    } catch (RobotException e) {
                        holdOnMain();           // the servo failed: stop and hold, keep serving
                        event("servoCycle", null, "hold: " + e.getMessage());
                    } catch (RuntimeException e) {
                        holdOnMain();
                        event("servoCycle", null, "hold: " + e);
                    }
                }
            }
        } finally {
            running = false;
            holdOnMain();
        }
    }

    private void holdOnMain() {
        robot.stopMotion();
        mode = Mode.IDLE;
        mainFree.set(true);
    }

    // -- connections ---------------------------------------------------------------------
    private void acceptLoop() {
        while (running) {
            Socket s;
            try {
                s = server.accept();
            } catch (IOException e) {
                break;                      // closed by stop()
            }
            if (client != null) {
                refused++;                  // one client at a time
                closeQuietly(s);
                continue;
            }
            try {
                s.setTcpNoDelay(true);
                out = s.getOutputStream();
            } catch (IOException e) {
                closeQuietly(s);
                continue;
            }
            client = s;
            final Socket c = s;
            Thread reader = new Thread(new Runnable() {
                public void run() {
                    serve(c);
                }
            }, "semgpbd-sunrise-reader");
            reader.setDaemon(true);
            reader.start();
        }
    }

    private void serve(Socket c) {
        boolean end = false;
        try {
            LineSplitter lines = new LineSplitter(c.getInputStream(), MAX_LINE);
            String line;
            while (running && (line = lines.readLine()) != null) {
                if (line.equals(LineSplitter.OVERLONG)) {
                    continue;
                }
                if (line.startsWith("end")) {
                    event("end", null, "none");
                    end = true;
                    break;
                }
                handle(line);
            }
        } catch (IOException e) {
            // the client left or the link broke: stop and hold
        } finally {
            robot.cancelMotion();           // a PTP or hand guiding ends at once
            submit(new Callable<String>() {
                public String call() {
                    holdOnMain();
                    event("disconnect", null, "hold");
                    return null;
                }
            });
            closeQuietly(c);
            synchronized (sendLock) {
                out = null;
            }
            client = null;
            if (end) {
                running = false;            // KST's end: the application ends
                stopLater();
            }
        }
    }

    private void stopLater() {
        Thread t = new Thread(new Runnable() {
            public void run() {
                try {
                    Thread.sleep(50);       // the hold task runs first
                } catch (InterruptedException e) {
                    // stop now
                }
                stop();
            }
        }, "semgpbd-sunrise-end");
        t.setDaemon(true);
        t.start();
    }

    private void send(String s) {
        synchronized (sendLock) {
            OutputStream o = out;
            if (o == null) {
                return;
            }
            try {
                o.write(s.getBytes(StandardCharsets.US_ASCII));
                o.flush();
            } catch (IOException e) {
                closeQuietly(client);       // the reader sees the link gone
            }
        }
    }

    private void reply(String name, double[] values, String text) {
        event(name, values, text == null ? "none" : text.trim());
        if (text != null) {
            send(text);
        }
    }

    private void event(String name, double[] values, String what) {
        if (listener != null) {
            try {
                listener.command(name, values == null ? new double[0] : values, what, mode);
            } catch (RuntimeException e) {
                // a listener must not break the protocol
            }
        }
    }

    private static void closeQuietly(Socket s) {
        if (s != null) {
            try {
                s.close();
            } catch (IOException e) {
                // already closed
            }
        }
    }

    // -- dispatch ------------------------------------------------------------------------
    private static String name(String line) {
        int i = line.indexOf('_');
        if (i < 0) {
            return line;
        }
        String head = line.substring(0, i);
        // KST's names that contain '_' themselves
        for (String n : new String[] {"Torques_ext_J", "Torques_m_J", "Eef_force", "Eef_moment", "Eef_pos"}) {
            if (line.equals(n)) {
                return n;
            }
        }
        return head;
    }

    /** KST 1.7's reader-thread prefixes (BackgroundTask order) and the sg extensions. */
    private static final String[] READER = {"jf_", "end", "jp", "vel", "cArtixanPosition", "stopDirectServoJoints",
        "DcSe", "getJointsPositions", "blueOn", "blueOff", "pin", "getPin", "sg"};
    /** KST 1.7's main-loop prefixes (MatlabToolboxServer.run). */
    private static final String[] MAIN = {"TFtrans", "startDirectServoJoints", "stDcEEf_", "stVelDcJoint_",
        "startSmartImpedneceJoints", "handGuiding", "preciseHandGuiding", "doPTPin", "doPTP!", "jRelVel", "Torques",
        "Eef"};

    private void handle(String line) {
        for (String p : READER) {
            if (line.startsWith(p)) {
                try {
                    reader(line, name(line));
                } catch (Wire.BadLine e) {
                    reply(name(line), null, NAK);
                } catch (RobotException e) {
                    reply(name(line), null, NAK);
                } catch (RuntimeException e) {
                    reply(name(line), null, NAK);
                }
                return;
            }
        }
        for (String p : MAIN) {
            if (line.startsWith(p)) {
                if (p.equals("Eef") && !(line.equals("Eef_force") || line.equals("Eef_moment")
                        || line.equals("Eef_pos"))) {
                    break;
                }
                main(line, name(line));
                return;
            }
        }
        event(name(line), null, "unknown");     // no reply
    }

    private void reader(String line, String n) throws Wire.BadLine, RobotException {
        if (n.equals("jf")) {
            double[] q = Wire.arguments(line, 7);
            jointTarget(q);
            reply(n, q, null);
        } else if (line.startsWith("jp")) {
            String[] names = {"jp", "jpExT", "jpMT", "jpEEfP", "jpJP", "jpEEfFrelEEF"};
            if (!contains(names, n)) {
                reply(n, null, null);
                return;
            }
            double[] q = Wire.arguments(line, 7);
            jointTarget(q);
            reply(n, q, n.equals("jp") ? DONE : query(n.substring(2)));
        } else if (line.startsWith("vel")) {
            reply(n, null, NAK);                    // velocity servo: not implemented
        } else if (line.startsWith("cArtixanPosition")) {
            try {
                eefTarget = Wire.arguments(line, 6);
            } catch (Wire.BadLine e) {
                // KST acknowledges it whatever it parsed
            }
            reply(n, eefTarget, DONE);
        } else if (n.equals("stopDirectServoJoints")) {
            if (mode.servo()) {
                onMain(new Callable<String>() {
                    public String call() {
                        holdOnMain();
                        return DONE;
                    }
                });
            }
            reply(n, null, DONE);
        } else if (line.startsWith("DcSe")) {
            String[] names = {"DcSeCar", "DcSeCarExT", "DcSeCarMT", "DcSeCarEEfP", "DcSeCarJP", "DcSeCarEEfFrelEEF"};
            if (!contains(names, n)) {
                reply(n, null, null);
                return;
            }
            double[] f = Wire.arguments(line, 6);
            if (mode == Mode.CART_SERVO) {
                robot.setCartesianTarget(f);
            }
            reply(n, f, n.equals("DcSeCar") ? null : query(n.substring(7)));
        } else if (n.equals("getJointsPositions")) {
            reply(n, null, Wire.numbers(robot.jointPositions()) + "\n");
        } else if (n.equals("blueOn") || n.equals("blueOff")) {
            reply(n, null, DONE);
        } else if (line.startsWith("pin")) {
            String[] names = {"pin1on", "pin1off", "pin2on", "pin2off", "pin11on", "pin11off", "pin12on", "pin12off"};
            reply(n, null, contains(names, line) ? DONE : null);
        } else if (line.startsWith("getPin")) {
            String[] names = {"getPin10", "getPin16", "getPin13", "getPin3", "getPin4"};
            reply(n, null, contains(names, line) ? "1\n\n" : null);   // the flangeless build: '1', empty line
        } else {
            extension(line, n);
        }
    }

    private void jointTarget(double[] q) {
        ptpTarget = q;
        if (mode == Mode.JOINT_SERVO) {
            robot.setJointTarget(q);
        }
    }

    /** A servo-mode query's reply: ExT, MT, EEfP (the pose), JP, EEfFrelEEF (3 forces). */
    private String query(String what) {
        double[] v;
        if (what.equals("ExT")) {
            v = robot.externalJointTorques();
        } else if (what.equals("MT")) {
            v = robot.measuredJointTorques();
        } else if (what.equals("EEfP")) {
            v = robot.toolPose();
        } else if (what.equals("JP")) {
            v = robot.jointPositions();
        } else {
            double[] w = robot.toolWrench();
            v = new double[] {w[0], w[1], w[2]};
        }
        return Wire.numbers(v) + "\n";
    }

    private String stateLine() {
        return Wire.numbers(Wire.concat(robot.jointPositions(), robot.toolPose(), robot.externalJointTorques(),
                robot.toolWrenchInBase())) + "\n";
    }

    // -- the semgpbd extensions (reader thread) -----------------------------------------------
    private void extension(String line, String n) throws Wire.BadLine, RobotException {
        if (n.equals("sgVersion")) {
            reply(n, null, EXTENSION_VERSION + "_" + robot.jointCount() + "_\n");
        } else if (n.equals("sgState")) {
            reply(n, null, stateLine());
        } else if (n.equals("sgCi")) {
            double[] v = Wire.arguments(line, 18);
            if (mode != Mode.CI) {
                reply(n, v, NAK);                   // no sgCiStart motion runs
                return;
            }
            double[] k = slice(v, 6, 12);
            double[] z = slice(v, 12, 18);
            checkGains(k, z);
            double[] now = robot.toolPose();
            double dx = v[0] - now[0], dy = v[1] - now[1], dz = v[2] - now[2];
            if (!(Math.sqrt(dx * dx + dy * dy + dz * dz) <= MAX_TARGET_MM)) {
                reply(n, v, NAK);                   // too far from the tool: the target is kept
                return;
            }
            robot.setImpedanceTarget(slice(v, 0, 6), k, z);
            reply(n, v, stateLine());
        } else if (n.equals("sgTcp")) {
            final double[] v = Wire.arguments(line, 3);
            if (!(Math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) <= TCP_MAX_MM)) {
                reply(n, v, NAK);
                return;
            }
            reply(n, v, onMain(new Callable<String>() {
                public String call() throws RobotException {
                    robot.setTool(new double[] {v[0], v[1], v[2], 0.0, 0.0, 0.0});
                    return DONE;
                }
            }));
        } else if (n.equals("sgCiStart")) {
            final double[] v = Wire.arguments(line, 13);
            final double[] k = slice(v, 0, 6);
            final double[] z = slice(v, 6, 12);
            checkGains(k, z);
            if (!(v[12] >= 0.0 && v[12] <= NULL_STIFFNESS_MAX)) {
                throw new Wire.BadLine("null-space stiffness outside [0, 100] N·m/rad");
            }
            endBlockingMotion();
            reply(n, v, onMain(new Callable<String>() {
                public String call() throws RobotException {
                    endMotion();
                    robot.startImpedanceServo(k, z, v[12]);
                    mode = Mode.CI;
                    return DONE;
                }
            }));
        } else if (n.equals("sgCiStop") || n.equals("sgGcOff")) {
            final Mode ends = n.equals("sgCiStop") ? Mode.CI : Mode.GC;
            reply(n, null, mode != ends ? DONE : onMain(new Callable<String>() {
                public String call() {
                    if (mode == ends) {
                        holdOnMain();
                    }
                    return DONE;
                }
            }));
        } else if (n.equals("sgGcOn")) {
            endBlockingMotion();
            reply(n, null, onMain(new Callable<String>() {
                public String call() throws RobotException {
                    endMotion();
                    robot.startGravityCompensation();
                    mode = Mode.GC;
                    return DONE;
                }
            }));
        } else {
            event(n, null, "unknown");          // an sg name we do not know: no reply
        }
    }

    /** Starting the impedance servo or gravity compensation ends a PTP or hand guiding under way. */
    private void endBlockingMotion() {
        if (mode == Mode.PTP || mode == Mode.HAND_GUIDING) {
            superseded = true;                  // its last ack is not sent (the Python emulator's rule)
            robot.cancelMotion();
        }
    }

    private void endMotion() {
        if (mode.servo()) {
            robot.stopMotion();
            mode = Mode.IDLE;
        }
    }

    private static void checkGains(double[] k, double[] z) throws Wire.BadLine {
        for (int i = 0; i < 6; i++) {
            double hi = i < 3 ? TRANSLATIONAL_STIFFNESS_MAX : ROTATIONAL_STIFFNESS_MAX;
            if (!(k[i] >= 0.0 && k[i] <= hi)) {
                throw new Wire.BadLine("stiffness " + i + " outside [0, " + hi + "]");
            }
            if (!(z[i] >= DAMPING_RATIO_MIN && z[i] <= DAMPING_RATIO_MAX)) {
                throw new Wire.BadLine("damping ratio " + i + " outside [0.1, 1]");
            }
        }
    }

    private FutureTask<String> submit(Callable<String> c) {
        FutureTask<String> t = new FutureTask<String>(c);
        tasks.add(t);
        return t;
    }

    /** Run {@code c} on the main loop and wait for its reply ({@code nak} on failure or after MAIN_WAIT_MS). */
    private String onMain(Callable<String> c) {
        FutureTask<String> t = submit(c);
        try {
            String r = t.get(MAIN_WAIT_MS, TimeUnit.MILLISECONDS);
            return r == null ? NAK : r;
        } catch (TimeoutException e) {
            t.cancel(false);                    // the main loop is blocked (PTP, hand guiding): not done
            return NAK;
        } catch (ExecutionException e) {
            return NAK;                         // the robot refused
        } catch (InterruptedException e) {
            Thread.currentThread().interrupt();
            return NAK;
        }
    }

    // -- KST main-loop commands ---------------------------------------------------------------
    private void main(final String line, final String n) {
        if (mode != Mode.IDLE || !mainFree.compareAndSet(true, false)) {
            event(n, null, "unanswered");       // the main loop is busy: nobody reads it
            return;
        }
        submit(new Callable<String>() {
            public String call() {
                String last;
                double[][] values = new double[1][];
                try {
                    last = mainCommand(line, n, values);
                } catch (Wire.BadLine e) {
                    last = NAK;
                } catch (RobotException e) {
                    mode = Mode.IDLE;
                    last = NAK;
                } catch (RuntimeException e) {
                    mode = Mode.IDLE;
                    last = NAK;
                }
                // free before the last reply: a client that sends its next command as soon as
                // it has the reply finds the main loop listening
                if (mode == Mode.IDLE) {
                    mainFree.set(true);
                }
                reply(n, values[0], last);
                return null;
            }
        });
    }

    /** Runs a main-loop command; returns its last reply (null: none); {@code values[0]} its numbers. */
    private String mainCommand(String line, String n, double[][] values) throws Wire.BadLine, RobotException {
        if (n.equals("TFtrans")) {
            double[] v = Wire.arguments(line, 6);
            values[0] = v;
            robot.setTool(v);
            return DONE;
        } else if (n.equals("startDirectServoJoints")) {
            robot.startJointServo();
            mode = Mode.JOINT_SERVO;
            return DONE;
        } else if (line.startsWith("stDcEEf_")) {
            robot.startCartesianServo();
            mode = Mode.CART_SERVO;
            return DONE;
        } else if (n.equals("handGuiding")) {
            superseded = false;
            mode = Mode.HAND_GUIDING;
            try {
                robot.handGuiding();
            } finally {
                mode = Mode.IDLE;
            }
            return superseded ? null : DONE;          // when the session ends
        } else if (n.equals("doPTPinJS")) {
            double[] q = ptpTarget;
            if (q == null) {
                return NAK;                           // no jp_ target yet
            }
            values[0] = q;
            superseded = false;
            reply(n, q, DONE);                        // accepted
            mode = Mode.PTP;
            boolean arrived;
            try {
                arrived = robot.ptp(q, relVel);
            } finally {
                mode = Mode.IDLE;
            }
            return superseded ? null : arrived ? DONE : "interrupted\n";
        } else if (n.equals("jRelVel")) {
            double[] v = Wire.arguments(line, 1);
            values[0] = v;
            if (!(v[0] > 0.0 && v[0] <= 1.0)) {
                return NAK;
            }
            relVel = v[0];
            return DONE;
        } else if (n.equals("Torques_ext_J")) {
            return Wire.numbers(robot.externalJointTorques()) + "\n";
        } else if (n.equals("Torques_m_J")) {
            return Wire.numbers(robot.measuredJointTorques()) + "\n";
        } else if (n.equals("Eef_pos")) {
            return Wire.numbers(robot.toolPose()) + "\n";
        } else if (n.equals("Eef_force") || n.equals("Eef_moment")) {
            double[] w = robot.toolWrench();
            int o = n.equals("Eef_force") ? 0 : 3;
            return Wire.numbers(new double[] {w[o], w[o + 1], w[o + 2]}) + "\n";
        } else if (n.startsWith("Torques")) {
            return null;                              // KST answers nothing else under this prefix
        } else {
            return NAK;                               // a KST motion this server does not implement
        }
    }

    // -- helpers ----------------------------------------------------------------------------
    private static double[] slice(double[] v, int from, int to) {
        double[] out = new double[to - from];
        System.arraycopy(v, from, out, 0, to - from);
        return out;
    }

    private static boolean contains(String[] names, String n) {
        for (String s : names) {
            if (s.equals(n)) {
                return true;
            }
        }
        return false;
    }
}
